#!/usr/bin/env sh
# Makes a throwaway SROS2-style DDS Security keystore for the twin's DDS command authority
# (decision 0014, docs/network-safety.md) in DIR (created; default ./dds-keystore), with
# openssl only (what `ros2 security create_keystore` / `create_enclave` make, same file names):
#
#   public/identity_ca.cert.pem, private/identity_ca.key.pem        identity CA (authentication)
#   public/permissions_ca.cert.pem, private/permissions_ca.key.pem  permissions CA (signs the XML)
#   enclaves/governance.xml, enclaves/governance.p7s                the domain's rules, signed
#   enclaves/ENCLAVE/  for ENCLAVE in twin, operator, observer:
#       cert.pem, key.pem (CN=ENCLAVE, issued by the identity CA), identity_ca.cert.pem,
#       permissions_ca.cert.pem, governance.p7s, permissions.xml, permissions.p7s
#   rogue/  a second permissions CA (rogue/permissions_ca.*) and the enclave rogue/observer:
#       the observer's identity (valid) with a permissions document that lets it publish the
#       drive commands, signed by the rogue CA: a participant that lies about its permissions
#
# Governance (domain 0..232): no unauthenticated participant, join access control on, discovery
# and liveliness encrypted, every topic's data and metadata encrypted (AES-GCM), read and write
# access control on every topic. rtps_protection_kind is NONE: with discovery, liveliness,
# metadata and data all protected, a whole-message MAC adds only the RTPS header and
# INFO_/HEARTBEAT/ACKNACK submessages of the builtin stateless endpoints, and the twin's
# telemetry pays for it twice. What decides who commands is the permissions, not the MAC.
#
# Permissions (the topic names are the DDS ones of ROS 2: rt/ topics, rq/ and rr/ services):
#   twin      publishes and subscribes everything
#   operator  publishes rt/spacegrains/drive/command and SetDrive requests, subscribes everything
#   observer  subscribes everything, publishes nothing
#
# EC P-256 keys (PKCS#8 PEM, unencrypted), valid for 2 days, the documents signed with
# `openssl smime -sign -text` (S/MIME multipart/signed, detached, the signer's certificate
# included) as SROS2 does. For tests and loopback demos only: never commit a keystore.
set -eu

out="${1:-dds-keystore}"
days=2
mkdir -p "$out"
cd "$out"
umask 077
mkdir -p public private enclaves rogue

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

ca() { # key, certificate, common name
    key "$1"
    openssl req -x509 -new -key "$1" -subj "/CN=$3" -days "$days" -sha256 \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,digitalSignature,keyCertSign,cRLSign" \
        -out "$2" 2>/dev/null
}

# Validity in the XML: from yesterday to the certificates' end (UTC, xs:dateTime).
not_before=$(date -u -d '-1 day' +%Y-%m-%dT%H:%M:%S)
not_after=$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)

sign() { # document, CA certificate, CA key
    openssl smime -sign -text -in "$1" -out "${1%.xml}.p7s" -signer "$2" -inkey "$3" 2>/dev/null
}

ca private/identity_ca.key.pem public/identity_ca.cert.pem "SpaceGrains DDS identity CA"
ca private/permissions_ca.key.pem public/permissions_ca.cert.pem "SpaceGrains DDS permissions CA"
ca rogue/permissions_ca.key.pem rogue/permissions_ca.cert.pem "SpaceGrains DDS permissions CA"

cat >enclaves/governance.xml <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds>
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range>
          <min>0</min>
          <max>232</max>
        </id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign enclaves/governance.xml public/permissions_ca.cert.pem private/permissions_ca.key.pem

# The rules of one grant: "all" (publish and subscribe *), "operator", "observer".
rules() {
    case "$1" in
    all) publish='<topic>*</topic>' ;;
    operator) publish='<topic>rt/spacegrains/drive/command</topic><topic>rq/spacegrains/drive/setRequest</topic>' ;;
    observer) publish='' ;;
    esac
    if [ -n "$publish" ]; then
        printf '          <publish><topics>%s</topics></publish>\n' "$publish"
    fi
    printf '          <subscribe><topics><topic>*</topic></topics></subscribe>\n'
}

permissions() { # file, common name, rules
    {
        cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds>
  <permissions>
    <grant name="$2">
      <subject_name>CN=$2</subject_name>
      <validity>
        <not_before>$not_before</not_before>
        <not_after>$not_after</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range>
            <min>0</min>
            <max>232</max>
          </id_range>
        </domains>
EOF
        rules "$3"
        cat <<EOF
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
    } >"$1"
}

enclave() { # directory, common name, rules, permissions CA certificate, its key
    mkdir -p "$1"
    key "$1/key.pem"
    openssl req -new -key "$1/key.pem" -subj "/CN=$2" -out "$1/req.csr" 2>/dev/null
    printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" >"$1/ext"
    openssl x509 -req -in "$1/req.csr" -CA public/identity_ca.cert.pem \
        -CAkey private/identity_ca.key.pem -CAcreateserial -days "$days" -sha256 \
        -extfile "$1/ext" -out "$1/cert.pem" 2>/dev/null
    rm -f "$1/req.csr" "$1/ext"
    cp public/identity_ca.cert.pem "$1/identity_ca.cert.pem"
    cp "$4" "$1/permissions_ca.cert.pem"
    cp enclaves/governance.p7s "$1/governance.p7s"
    permissions "$1/permissions.xml" "$2" "$3"
    sign "$1/permissions.xml" "$4" "$5"
}

perm_ca="public/permissions_ca.cert.pem"
perm_key="private/permissions_ca.key.pem"
enclave enclaves/twin twin all "$perm_ca" "$perm_key"
enclave enclaves/operator operator operator "$perm_ca" "$perm_key"
enclave enclaves/observer observer observer "$perm_ca" "$perm_key"
# The observer's identity with the operator's rules, signed by the rogue permissions CA. A
# participant trusts one permissions CA for both documents, so the rogue enclave's governance
# (the same rules) is signed by the rogue CA too: its own checks pass, the twin's must not.
cp enclaves/governance.xml rogue/governance.xml
sign rogue/governance.xml rogue/permissions_ca.cert.pem rogue/permissions_ca.key.pem
enclave rogue/observer observer operator rogue/permissions_ca.cert.pem rogue/permissions_ca.key.pem
cp rogue/governance.p7s rogue/observer/governance.p7s
rm -f public/*.srl private/*.srl ./*.srl
chmod 644 public/*.pem enclaves/*/cert.pem enclaves/*/*_ca.cert.pem
