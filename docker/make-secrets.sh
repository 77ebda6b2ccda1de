#!/bin/sh
# The compose swarm's secrets (docs/SECURITY.md): its own CA, one member certificate that every
# container shows (common name compose-diamond-member, the one the access control admits) and the
# secrets file docker/missions/compose-diamond.yaml names (/secrets/swarm.yaml in the containers).
# Written to docker/secrets/ (ignored by git), the keys readable by their owner only.
set -eu
out="$(dirname "$0")/secrets"
mkdir -p "$out"
cd "$out"
umask 077
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout ca.key -out ca.pem \
  -days 365 -subj /CN=compose-diamond-ca -addext basicConstraints=critical,CA:TRUE \
  -addext keyUsage=critical,keyCertSign
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout member.key -out member.csr \
  -subj /CN=compose-diamond-member
printf 'subjectAltName=DNS:localhost\nextendedKeyUsage=serverAuth,clientAuth\n' > ext.cnf
openssl x509 -req -in member.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out member.pem -days 365 \
  -extfile ext.cnf
rm -f member.csr ext.cnf ca.srl
cat > swarm.yaml <<'YAML'
tls:
  root_ca_certificate: ca.pem
  certificate: member.pem
  private_key: member.key
members:
  cert_common_names: [compose-diamond-member]
YAML
chmod 644 ca.pem member.pem swarm.yaml
echo "secrets in $out: ca.pem, member.pem, member.key, swarm.yaml (ca.key: keep it, or delete it)"
