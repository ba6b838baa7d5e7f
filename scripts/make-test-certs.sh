#!/usr/bin/env sh
# Makes throwaway TLS credentials for the twin's Zenoh command authority (docs/zenoh.md,
# "Command authority"; decision 0014) in OUT_DIR (created; default ./certs):
#
#   ca.crt, ca.key             a test CA ("SpaceGrains test CA")
#   twin.crt, twin.key         the twin (CN spacegrains-twin; SAN IP 127.0.0.1, DNS localhost)
#   operator.crt, operator.key the authorised sender (CN spacegrains-operator): may command
#   observer.crt, observer.key same CA, CN spacegrains-observer: may connect and watch, not command
#   rogue-ca.crt, rogue-ca.key another CA
#   rogue.crt, rogue.key       CN spacegrains-operator, but signed by the other CA: refused at
#                              the TLS handshake (mutual TLS), whatever its name says
#
# EC P-256 keys (PKCS#8 PEM), valid for 2 days. For tests and loopback demos only: the keys are
# not protected, and the tests make fresh ones in a temporary directory every run. Never commit
# them, never use them beyond this machine.
set -eu

out="${1:-certs}"
days=2
mkdir -p "$out"
cd "$out"
umask 077

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1.key" 2>/dev/null; }

ca() { # name, common name
    key "$1"
    openssl req -x509 -new -key "$1.key" -subj "/O=SpaceGrains test/CN=$2" -days "$days" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$1.crt" 2>/dev/null
}

leaf() { # name, common name, issuing CA, extra extensions
    key "$1"
    openssl req -new -key "$1.key" -subj "/O=SpaceGrains test/CN=$2" -out "$1.csr" 2>/dev/null
    printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" "$4" >"$1.ext"
    openssl x509 -req -in "$1.csr" -CA "$3.crt" -CAkey "$3.key" -CAcreateserial -days "$days" \
        -extfile "$1.ext" -out "$1.crt" 2>/dev/null
    rm -f "$1.csr" "$1.ext"
}

ca ca "SpaceGrains test CA"
ca rogue-ca "SpaceGrains rogue CA"
# The twin listens (TLS server) and may connect to a router (TLS client).
leaf twin spacegrains-twin ca \
    "extendedKeyUsage=serverAuth,clientAuth
subjectAltName=IP:127.0.0.1,DNS:localhost"
leaf operator spacegrains-operator ca "extendedKeyUsage=clientAuth"
leaf observer spacegrains-observer ca "extendedKeyUsage=clientAuth"
leaf rogue spacegrains-operator rogue-ca "extendedKeyUsage=clientAuth"
rm -f ./*.srl
chmod 644 ./*.crt
