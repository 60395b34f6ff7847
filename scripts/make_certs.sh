#!/usr/bin/env bash
# Make a private CA and certificates for Zenoh's TLS links (rustls wants X.509 v3 with a
# subjectAltName; the CA needs basicConstraints CA:TRUE).
#
#   scripts/make_certs.sh DIR [HOSTNAME_OR_IP...]
#
# Writes into DIR:
#   ca.pem, ca-key.pem          the CA; ca.pem goes to every machine (root_ca_certificate)
#   server.pem, server-key.pem  the router's certificate (listen_certificate / listen_private_key),
#                               valid for localhost, 127.0.0.1, ::1 and every name given
#   client.pem, client-key.pem  a client certificate, only needed with enable_mtls
# An existing CA in DIR is reused, so adding a host name re-issues the server certificate only.
# Keep ca-key.pem and the *-key.pem files private (they are written with mode 600).
set -euo pipefail

if [[ $# -lt 1 || $1 == -h || $1 == --help ]]; then
    echo "usage: $0 DIR [HOSTNAME_OR_IP...]" >&2
    exit 2
fi
command -v openssl >/dev/null || { echo "make_certs: openssl not found" >&2; exit 1; }

DIR=$1
shift
DAYS=${DAYS:-825}
mkdir -p "$DIR"
umask 077

# subjectAltName: localhost and loopback always, then each argument as an IP or a DNS name.
san="DNS:localhost,IP:127.0.0.1,IP:::1"
for name in "$@"; do
    if [[ $name =~ ^[0-9.]+$ || $name == *:* ]]; then
        san+=",IP:$name"
    else
        san+=",DNS:$name"
    fi
done

if [[ ! -f $DIR/ca.pem || ! -f $DIR/ca-key.pem ]]; then
    openssl req -x509 -new -newkey rsa:2048 -nodes -sha256 -days "$DAYS" \
        -keyout "$DIR/ca-key.pem" -out "$DIR/ca.pem" -subj "/CN=Baltazar CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -addext "subjectKeyIdentifier=hash" 2>/dev/null
fi

# issue NAME CN SAN EKU
issue() {
    local name=$1 cn=$2 alt=$3 eku=$4 ext
    ext=$(mktemp)
    printf '%s\n' \
        "basicConstraints=critical,CA:FALSE" \
        "keyUsage=critical,digitalSignature,keyEncipherment" \
        "extendedKeyUsage=$eku" \
        "subjectKeyIdentifier=hash" \
        "authorityKeyIdentifier=keyid" >"$ext"
    [[ -n $alt ]] && echo "subjectAltName=$alt" >>"$ext"
    openssl req -new -newkey rsa:2048 -nodes -sha256 \
        -keyout "$DIR/$name-key.pem" -out "$DIR/$name.csr" -subj "/CN=$cn" 2>/dev/null
    openssl x509 -req -in "$DIR/$name.csr" -CA "$DIR/ca.pem" -CAkey "$DIR/ca-key.pem" \
        -CAcreateserial -days "$DAYS" -sha256 -extfile "$ext" -out "$DIR/$name.pem" 2>/dev/null
    rm -f "$DIR/$name.csr" "$ext"
    openssl verify -CAfile "$DIR/ca.pem" "$DIR/$name.pem" >/dev/null
}

issue server "${1:-localhost}" "$san" serverAuth
issue client baltazar-actor "DNS:baltazar-actor" clientAuth
chmod 644 "$DIR/ca.pem" "$DIR/server.pem" "$DIR/client.pem"
echo "make_certs: wrote $DIR/{ca,server,client}.pem (server SAN: $san)"
