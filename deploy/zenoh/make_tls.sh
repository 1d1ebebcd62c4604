#!/usr/bin/env bash
# A private CA and the router's TLS certificate, with the openssl CLI:
#   deploy/zenoh/make_tls.sh [OUT_DIR] [ROUTER_NAME_OR_IP ...]
# OUT_DIR defaults to deploy/zenoh/secrets/tls; names default to "zenoh localhost 127.0.0.1"
# (the compose service name, and loopback). Writes ca.pem (give it to every client as
# root_ca_certificate), ca-key.pem (keep it offline), router.pem and router-key.pem (the
# router's listen_certificate and listen_private_key). Keys are EC P-256, mode 0600.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/secrets/tls}"
shift || true
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(zenoh localhost 127.0.0.1)
days="${RAILSTEP_TLS_DAYS:-825}"

umask 077
mkdir -p "$out"
san=""
for name in "${names[@]}"; do
  if [[ "$name" =~ ^[0-9.]+$ || "$name" == *:* ]]; then san+="IP:$name,"; else san+="DNS:$name,"; fi
done
san="${san%,}"

openssl ecparam -name prime256v1 -genkey -noout -out "$out/ca-key.pem"
openssl req -x509 -new -key "$out/ca-key.pem" -sha256 -days "$days" -subj "/CN=railstep-ca" \
  -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" -out "$out/ca.pem"

openssl ecparam -name prime256v1 -genkey -noout -out "$out/router-key.raw.pem"
# PKCS#8: the form zenoh's rustls loader reads for every key type
openssl pkcs8 -topk8 -nocrypt -in "$out/router-key.raw.pem" -out "$out/router-key.pem"
rm -f "$out/router-key.raw.pem"
openssl req -new -key "$out/router-key.pem" -subj "/CN=railstep-router" -out "$out/router.csr"
printf 'subjectAltName=%s\nbasicConstraints=critical,CA:FALSE\nextendedKeyUsage=serverAuth\n' \
  "$san" > "$out/router.ext"
openssl x509 -req -in "$out/router.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" \
  -CAcreateserial -days "$days" -sha256 -extfile "$out/router.ext" -out "$out/router.pem" \
  2>/dev/null
rm -f "$out/router.csr" "$out/router.ext" "$out/ca.srl"
chmod 0644 "$out/ca.pem" "$out/router.pem"
echo "wrote $out/{ca,router}.pem and keys for: ${names[*]}"
