// An independent DDS Security peer for the twin's command path (decision 0014): a Fast DDS
// 2.9 participant (Debian's libfastrtps-dev, its builtin plugins PKI-DH, Access-Permissions and
// AES-GCM-GMAC) that publishes spacegrains_msgs/msg/DriveCommand on rt/spacegrains/drive/command
// as a ROS 2 node's writer would, on 127.0.0.1 only (UDPv4, no shared memory).
//
//   fastdds_secure ENCLAVE|--plain COUNT ID [WAIT_S] [command|request|both]
//
// ENCLAVE: an SROS2 enclave directory (scripts/make-dds-security.sh: cert.pem, key.pem,
// identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s, permissions.p7s);
// --plain: no security at all. Waits up to WAIT_S (default 15) seconds for a matched reader,
// then writes COUNT commands with id ID, 50 ms apart (whether matched or not), and waits up to
// 3 s for their acknowledgements. With `request` it writes them as SetDrive requests instead
// (rq/spacegrains/drive/setRequest, spacegrains_msgs::srv::dds_::SetDrive_Request_, the same
// fields and CDR), as an rmw_fastrtps client's request writer does (the request id is the
// sample's writer GUID and sequence number; the replies are not read); with `both`, each
// command is written on both (COUNT of each). Prints one line per step on stdout:
//   writer created | writer refused (local access control)
//   matched N      (writers with a matched reader when the writes begin)
//   published N    (writes that returned OK, all writers)
//   authentication <guid prefix> <authorized|unauthorized>   (Fast DDS's handshake outcome)
// Exit status 0; 2 on a usage or setup error; 3 when the writer is refused locally.
//
// Built by bridge/tests/dds_security.rs with
//   g++ -std=c++17 -O1 fastdds_secure.cpp -o fastdds_secure -lfastrtps -lfastcdr
// The DriveCommand CDR is written by hand (no fastddsgen here): CDR little endian, uint32 id,
// uint8 piston, 3 bytes of padding, then four float64 (amplitude_m, frequency_hz, phase_rad,
// ramp_s): 40 bytes after the 4-byte encapsulation header.

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

namespace {

struct DriveCommand {
    uint32_t id = 0;
    uint8_t piston = 0;
    double amplitude_m = 0.0;
    double frequency_hz = 0.0;
    double phase_rad = 0.0;
    double ramp_s = 0.0;
};

constexpr uint32_t kCdrBytes = 40;

class DriveCommandType : public TopicDataType {
public:
    explicit DriveCommandType(const char* name) {
        setName(name);
        m_typeSize = kCdrBytes + 4;  // with the encapsulation header
        m_isGetKeyDefined = false;
    }

    bool serialize(void* data, SerializedPayload_t* payload) override {
        const auto* c = static_cast<const DriveCommand*>(data);
        if (payload->max_size < kCdrBytes + 4) {
            return false;
        }
        uint8_t* out = payload->data;
        out[0] = 0x00;  // CDR_LE
        out[1] = 0x01;
        out[2] = 0x00;
        out[3] = 0x00;
        uint8_t* body = out + 4;
        std::memset(body, 0, kCdrBytes);
        std::memcpy(body + 0, &c->id, 4);  // the host (x86-64) is little endian
        body[4] = c->piston;
        std::memcpy(body + 8, &c->amplitude_m, 8);
        std::memcpy(body + 16, &c->frequency_hz, 8);
        std::memcpy(body + 24, &c->phase_rad, 8);
        std::memcpy(body + 32, &c->ramp_s, 8);
        payload->length = kCdrBytes + 4;
        payload->encapsulation = CDR_LE;
        return true;
    }

    bool deserialize(SerializedPayload_t* payload, void* data) override {
        if (payload->length < kCdrBytes + 4 || payload->data[1] != 0x01) {
            return false;
        }
        auto* c = static_cast<DriveCommand*>(data);
        const uint8_t* body = payload->data + 4;
        std::memcpy(&c->id, body + 0, 4);
        c->piston = body[4];
        std::memcpy(&c->amplitude_m, body + 8, 8);
        std::memcpy(&c->frequency_hz, body + 16, 8);
        std::memcpy(&c->phase_rad, body + 24, 8);
        std::memcpy(&c->ramp_s, body + 32, 8);
        return true;
    }

    std::function<uint32_t()> getSerializedSizeProvider(void*) override {
        return [] { return kCdrBytes + 4; };
    }

    void* createData() override { return new DriveCommand(); }

    void deleteData(void* data) override { delete static_cast<DriveCommand*>(data); }

    bool getKey(void*, InstanceHandle_t*, bool) override { return false; }

    bool is_bounded() const override { return true; }
};

class Listener : public DomainParticipantListener {
public:
    /// Writers with at least one matched reader.
    std::atomic<int> matched{0};

    void on_publication_matched(DataWriter*, const PublicationMatchedStatus& info) override {
        if (info.current_count_change > 0 && info.current_count == 1) {
            ++matched;
        } else if (info.current_count_change < 0 && info.current_count == 0) {
            --matched;
        }
    }

    void onParticipantAuthentication(
        DomainParticipant*,
        eprosima::fastrtps::rtps::ParticipantAuthenticationInfo&& info) override {
        using Status = eprosima::fastrtps::rtps::ParticipantAuthenticationInfo;
        std::cout << "authentication " << info.guid.guidPrefix << " "
                  << (info.status == Status::AUTHORIZED_PARTICIPANT ? "authorized" : "unauthorized")
                  << std::endl;
    }
};

void security_properties(DomainParticipantQos& qos, const std::string& dir) {
    auto& p = qos.properties().properties();
    const std::string file = "file://" + dir + "/";
    p.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_ca", file + "identity_ca.cert.pem");
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_certificate", file + "cert.pem");
    p.emplace_back("dds.sec.auth.builtin.PKI-DH.private_key", file + "key.pem");
    p.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
    p.emplace_back(
        "dds.sec.access.builtin.Access-Permissions.permissions_ca", file + "permissions_ca.cert.pem");
    p.emplace_back("dds.sec.access.builtin.Access-Permissions.governance", file + "governance.p7s");
    p.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions", file + "permissions.p7s");
    p.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 4) {
        std::cerr << "usage: fastdds_secure ENCLAVE|--plain COUNT ID [WAIT_S] [command|request|both]"
                  << std::endl;
        return 2;
    }
    const std::string enclave = argv[1];
    const int count = std::atoi(argv[2]);
    const uint32_t id = static_cast<uint32_t>(std::strtoul(argv[3], nullptr, 10));
    const int wait_s = argc > 4 ? std::atoi(argv[4]) : 15;
    // Which writers: the command topic, the SetDrive request topic, or both (one participant:
    // the DDS Security GUID prefix is derived from the certificate's subject, so two processes
    // of one enclave differ only in its last 6 bytes).
    const std::string what = argc > 5 ? argv[5] : "command";
    struct Target {
        const char* topic;
        const char* type;
    };
    std::vector<Target> targets;
    if (what == "command" || what == "both") {
        targets.push_back({"rt/spacegrains/drive/command", "spacegrains_msgs::msg::dds_::DriveCommand_"});
    }
    if (what == "request" || what == "both") {
        targets.push_back(
            {"rq/spacegrains/drive/setRequest", "spacegrains_msgs::srv::dds_::SetDrive_Request_"});
    }
    if (targets.empty()) {
        std::cerr << "unknown writers " << what << ": command, request or both" << std::endl;
        return 2;
    }

    DomainParticipantQos pqos;
    pqos.name(enclave == "--plain" ? "plain" : enclave);
    if (enclave != "--plain") {
        security_properties(pqos, enclave);
    }
    // 127.0.0.1 only: no shared memory, no other interface.
    auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
    udp->interfaceWhiteList.emplace_back("127.0.0.1");
    pqos.transport().use_builtin_transports = false;
    pqos.transport().user_transports.push_back(udp);

    Listener listener;
    auto* factory = DomainParticipantFactory::get_instance();
    DomainParticipant* participant =
        factory->create_participant(0, pqos, &listener, StatusMask::all());
    if (participant == nullptr) {
        std::cerr << "cannot create the participant (security configuration of " << enclave
                  << " refused?)" << std::endl;
        return 2;
    }
    Publisher* publisher = participant->create_publisher(PUBLISHER_QOS_DEFAULT);
    if (publisher == nullptr) {
        std::cerr << "cannot create the publisher" << std::endl;
        return 2;
    }
    DataWriterQos wqos = DATAWRITER_QOS_DEFAULT;
    wqos.reliability().kind = RELIABLE_RELIABILITY_QOS;
    wqos.durability().kind = VOLATILE_DURABILITY_QOS;
    wqos.history().kind = KEEP_LAST_HISTORY_QOS;
    wqos.history().depth = 100;
    std::vector<DataWriter*> writers;
    for (const Target& t : targets) {
        TypeSupport type(new DriveCommandType(t.type));
        type.register_type(participant);
        Topic* topic = participant->create_topic(t.topic, type.get_type_name(), TOPIC_QOS_DEFAULT);
        if (topic == nullptr) {
            std::cerr << "cannot create the topic " << t.topic << std::endl;
            return 2;
        }
        DataWriter* writer = publisher->create_datawriter(topic, wqos, &listener, StatusMask::all());
        if (writer == nullptr) {
            std::cout << "writer refused (local access control)" << std::endl;
            // No teardown: Fast DDS 2.9.1 sometimes dies in delete_participant after a refused
            // writer (seen once in the test: killed by a signal after this line).
            std::_Exit(3);
        }
        writers.push_back(writer);
    }
    std::cout << "writer created" << std::endl;

    const int wanted = static_cast<int>(writers.size());
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(wait_s);
    while (listener.matched < wanted && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    // Give the reader's side its match of this writer too (discovery is two-way).
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    std::cout << "matched " << listener.matched << std::endl;

    int published = 0;
    for (int i = 0; i < count; ++i) {
        DriveCommand c;
        c.id = id;
        c.piston = 2;
        c.amplitude_m = 0.001;
        c.frequency_hz = 20.0;
        for (DataWriter* writer : writers) {
            if (writer->write(&c)) {
                ++published;
            }
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    for (DataWriter* writer : writers) {
        writer->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(3, 0));
    }
    std::cout << "published " << published << std::endl;

    participant->delete_contained_entities();
    factory->delete_participant(participant);
    return 0;
}
