#!/usr/bin/env bash
# A CA, a router certificate for HOST (default localhost) and a client certificate,
# for deploy/router-tls.json5 and deploy/client-tls.json5. Usage: make-certs.sh DIR [HOST]
set -euo pipefail
dir=${1:?usage: make-certs.sh DIR [HOST]}
host=${2:-localhost}
# an address needs an IP entry: a TLS client checks an address against those only
if [[ $host =~ ^[0-9.]+$ || $host == *:* ]]; then san="IP:$host"; else san="DNS:$host"; fi
mkdir -p "$dir"
cd "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -days 365 -subj "/CN=moomdp-ca" -keyout ca-key.pem -out ca.pem 2>/dev/null
for name in router client; do
  openssl req -newkey rsa:2048 -nodes -subj "/CN=$name" -keyout "$name-key.pem" -out "$name.csr" 2>/dev/null
  printf 'subjectAltName=%s\n' "$san" > "$name.ext"
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 365 \
    -extfile "$name.ext" -out "$name.pem" 2>/dev/null
  rm "$name.csr" "$name.ext"
done
echo "wrote ca.pem, router.pem, router-key.pem, client.pem, client-key.pem in $dir"
