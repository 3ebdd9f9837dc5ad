"""A mission's own certificate authority and the hub's TLS certificate (``tsotan credentials --tls``).

Zenoh's TLS link checks that the hub's certificate is signed by a CA the
client trusts and that it names the host the client connects to. A mission
deployment needs nothing more than a private CA made for it: its key signs the
hub's certificate once and is then thrown away (nobody can sign another hub
with it later), and every client trusts the CA's certificate, carried in its
credential file. Keys are ECDSA P-256, certificates valid for `days`.
"""

from __future__ import annotations

import datetime
import ipaddress
from dataclasses import dataclass
from typing import Sequence

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

DEFAULT_DAYS = 365


@dataclass(frozen=True)
class HubCertificates:
    """PEM texts: the CA's certificate (for clients), the hub's certificate and its private key."""

    ca: str
    certificate: str
    private_key: str


def _subject_names(names: Sequence[str]) -> list[x509.GeneralName]:
    general: list[x509.GeneralName] = []
    for name in names:
        try:
            general.append(x509.IPAddress(ipaddress.ip_address(name.strip("[]"))))
        except ValueError:
            if not name or any(c.isspace() or c in "/:" for c in name):
                raise ValueError(f"a TLS name must be a host name or an IP address, got {name!r}") from None
            general.append(x509.DNSName(name))
    return general


def make_hub_certificates(names: Sequence[str], mission: str, days: int = DEFAULT_DAYS) -> HubCertificates:
    """A fresh CA and a hub certificate for `names` (host names and IP addresses) signed by it."""
    names = list(dict.fromkeys(names))
    if not names:
        raise ValueError("the hub's certificate needs at least one name (--names)")
    if not (isinstance(days, int) and days >= 1):
        raise ValueError(f"a certificate's validity must be at least one day, got {days!r}")
    subject_names = _subject_names(names)
    now = datetime.datetime.now(datetime.timezone.utc)
    valid = dict(not_valid_before=now - datetime.timedelta(minutes=5),
                 not_valid_after=now + datetime.timedelta(days=days))
    ca_key, hub_key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"tsotan mission {mission} CA")])
    ca = (x509.CertificateBuilder(subject_name=ca_name, issuer_name=ca_name, public_key=ca_key.public_key(),
                                  serial_number=x509.random_serial_number(), **valid)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                       crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    hub = (x509.CertificateBuilder(subject_name=x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0])]),
                                   issuer_name=ca_name, public_key=hub_key.public_key(),
                                   serial_number=x509.random_serial_number(), **valid)
           .add_extension(x509.SubjectAlternativeName(subject_names), critical=False)
           .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
           .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
           .sign(ca_key, hashes.SHA256()))
    pem = serialization.Encoding.PEM
    return HubCertificates(
        ca=ca.public_bytes(pem).decode("ascii"),
        certificate=hub.public_bytes(pem).decode("ascii"),
        private_key=hub_key.private_bytes(pem, serialization.PrivateFormat.PKCS8,
                                          serialization.NoEncryption()).decode("ascii"))
