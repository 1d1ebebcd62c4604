"""zenoh over TLS, as deploy/zenoh/README.md describes it.

A CA made here (with ``cryptography``, and again with deploy/zenoh/make_tls.sh, the openssl
CLI), a router certificate for 127.0.0.1, the shipped router config (auth and ACL) listening
on ``tls/127.0.0.1:<port>``, clients trusting that CA. A client trusting another CA, and a
plain TCP client, are refused.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import shutil
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from services.common.zenoh_config import open_session
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until
from tests.test_security_zenoh import (
    DEPLOY,
    SERVICES,
    Samples,
    client_config,
    insert,
    router_config,
    secrets_dir,  # noqa: F401 (a fixture)
)

try:  # a dev dependency; without it only the certificates of make_tls.sh are tried
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID
except ImportError:
    x509 = None  # type: ignore[assignment]


def need_cryptography() -> None:
    if x509 is None:
        pytest.skip("pip install cryptography")


REFUSED_TIMEOUT_MS = 500


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    path.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    path.chmod(0o600)


def make_ca(
    directory: Path, name: str
) -> tuple[Path, x509.Certificate, ec.EllipticCurvePrivateKey]:
    """A self-signed CA certificate (PEM at directory/<name>.pem) and its key."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    certificate = (
        x509.CertificateBuilder()
        .subject_name(_name(name))
        .issuer_name(_name(name))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )  # fmt: skip
        .sign(key, hashes.SHA256())
    )
    path = directory / f"{name}.pem"
    path.write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    return path, certificate, key


def make_router_certificate(
    directory: Path, ca: x509.Certificate, ca_key: ec.EllipticCurvePrivateKey
) -> tuple[Path, Path]:
    """The router's certificate for 127.0.0.1 and localhost, signed by ``ca``; its key."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    certificate = (
        x509.CertificateBuilder()
        .subject_name(_name("railstep-router"))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName(
                [x509.IPAddress(ipaddress.ip_address("127.0.0.1")), x509.DNSName("localhost")]
            ),
            critical=False,
        )
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    cert_path, key_path = directory / "router.pem", directory / "router-key.pem"
    cert_path.write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    _write_key(key_path, key)
    return cert_path, key_path


def certificates_by_cryptography(directory: Path) -> tuple[Path, Path, Path, Path]:
    """(CA, another CA, router certificate, router key) made with ``cryptography``."""
    need_cryptography()
    ca_path, ca, ca_key = make_ca(directory, "railstep-ca")
    other_ca_path, _, _ = make_ca(directory, "another-ca")
    cert_path, key_path = make_router_certificate(directory, ca, ca_key)
    return ca_path, other_ca_path, cert_path, key_path


def certificates_by_make_tls(directory: Path) -> tuple[Path, Path, Path, Path]:
    """The same made by deploy/zenoh/make_tls.sh, run twice for two unrelated CAs."""
    if shutil.which("openssl") is None:
        pytest.skip("no openssl CLI")
    for name in ("ours", "other"):
        done = subprocess.run(
            ["bash", str(DEPLOY / "make_tls.sh"), str(directory / name), "127.0.0.1"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
    ours = directory / "ours"
    return (
        ours / "ca.pem",
        directory / "other" / "ca.pem",
        ours / "router.pem",
        ours / "router-key.pem",
    )


MAKERS = {"cryptography": certificates_by_cryptography, "make_tls.sh": certificates_by_make_tls}


@pytest.fixture(scope="module", params=sorted(MAKERS))
def tls(request, tmp_path_factory, secrets_dir) -> Iterator[dict[str, object]]:  # noqa: F811
    directory = tmp_path_factory.mktemp("tls")
    ca_path, other_ca_path, cert_path, key_path = MAKERS[request.param](directory)
    port = free_tcp_endpoint().rsplit(":", 1)[1]
    endpoint = f"tls/127.0.0.1:{port}"
    config = router_config(secrets_dir, endpoint)
    insert(config, "transport/link/tls/listen_certificate", str(cert_path))
    insert(config, "transport/link/tls/listen_private_key", str(key_path))
    router = open_session(config)
    yield {
        "endpoint": endpoint,
        "ca": ca_path,
        "other_ca": other_ca_path,
        "secrets": secrets_dir,
        "port": port,
    }
    router.close()


def tls_client(tls: dict[str, object], user: str, ca: Path, timeout_ms: int) -> zenoh.Config:
    config = client_config(tls["secrets"], user, str(tls["endpoint"]), timeout_ms)  # type: ignore[arg-type]
    return insert(config, "transport/link/tls/root_ca_certificate", str(ca))


def test_pub_sub_over_tls_with_auth_and_acl(tls):
    heard: list[bytes] = []
    changed = threading.Condition()

    def on_sample(sample: zenoh.Sample) -> None:
        with changed:
            heard.append(sample.payload.to_bytes())
            changed.notify_all()

    timeout = int(PATIENCE_S * 1000)
    with (
        zenoh.open(tls_client(tls, "viewer", tls["ca"], timeout)) as viewer,
        zenoh.open(tls_client(tls, "api", tls["ca"], timeout)) as api,
        zenoh.open(tls_client(tls, "robot", tls["ca"], timeout)) as robot,
    ):
        subscriber = viewer.declare_subscriber("railstep/**", on_sample)

        def delivered() -> bool:
            robot.put("railstep/target", b"robot target")  # forbidden by the ACL
            robot.put("railstep/log/robot", b"robot marker")  # allowed, after it
            api.put("railstep/target", b"api target over tls")
            with changed:
                return changed.wait_for(
                    lambda: {b"robot marker", b"api target over tls"} <= set(heard), 0.2
                )

        assert wait_until(delivered)
        assert b"robot target" not in heard
        subscriber.undeclare()


def test_a_client_trusting_another_ca_is_refused(tls):
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(tls_client(tls, "api", tls["other_ca"], REFUSED_TIMEOUT_MS))


def test_a_plain_tcp_client_is_refused_on_the_tls_port(tls):
    config = client_config(
        tls["secrets"], "api", f"tcp/127.0.0.1:{tls['port']}", REFUSED_TIMEOUT_MS
    )
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(config)


def make_client_certificate(
    directory: Path, ca: x509.Certificate, ca_key: ec.EllipticCurvePrivateKey, name: str
) -> tuple[Path, Path]:
    """A client certificate (common name ``name``, client auth) signed by ``ca``; its key."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    certificate = (
        x509.CertificateBuilder()
        .subject_name(_name(name))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    cert_path, key_path = directory / f"{name}.pem", directory / f"{name}-key.pem"
    cert_path.write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    _write_key(key_path, key)
    return cert_path, key_path


def mtls_router(
    directory: Path, secrets: Path, names: list[str]
) -> tuple[str, Path, zenoh.Config, dict[str, tuple[Path, Path]]]:
    """A router as shipped plus mutual TLS, whose ACL subjects need the user name AND a client
    certificate of the same common name; (endpoint, CA, config, {name: (cert, key)})."""
    ca_path, ca, ca_key = make_ca(directory, "railstep-ca")
    cert_path, key_path = make_router_certificate(directory, ca, ca_key)
    clients = {name: make_client_certificate(directory, ca, ca_key, name) for name in names}
    endpoint = "tls/127.0.0.1:" + free_tcp_endpoint().rsplit(":", 1)[1]
    config = router_config(secrets, endpoint)
    for key, value in (
        ("listen_certificate", str(cert_path)),
        ("listen_private_key", str(key_path)),
        ("root_ca_certificate", str(ca_path)),
        ("enable_mtls", True),
    ):
        insert(config, f"transport/link/tls/{key}", value)
    subjects = [{"id": user, "usernames": [user], "cert_common_names": [user]} for user in SERVICES]
    insert(config, "access_control/subjects", subjects)
    return endpoint, ca_path, config, clients


def mtls_client(
    endpoint: str, secrets: Path, ca: Path, user: str, certificate: tuple[Path, Path]
) -> zenoh.Config:
    config = tls_client({"endpoint": endpoint, "secrets": secrets}, user, ca, 2000)
    insert(config, "transport/link/tls/enable_mtls", True)
    insert(config, "transport/link/tls/connect_certificate", str(certificate[0]))
    return insert(config, "transport/link/tls/connect_private_key", str(certificate[1]))


def test_mutual_tls_refuses_a_client_without_a_certificate(tmp_path, secrets_dir):  # noqa: F811
    need_cryptography()
    endpoint, ca, config, certificates = mtls_router(tmp_path, secrets_dir, ["api"])
    router = open_session(config)
    try:
        with_certificate = mtls_client(endpoint, secrets_dir, ca, "api", certificates["api"])
        with zenoh.open(with_certificate) as session:
            assert list(session.info.routers_zid())
        tls = {"endpoint": endpoint, "secrets": secrets_dir}
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(tls_client(tls, "api", ca, REFUSED_TIMEOUT_MS))
    finally:
        router.close()


def test_acl_subjects_by_certificate_name_bind_a_user_to_its_certificate(
    tmp_path,
    secrets_dir,  # noqa: F811
):
    """With mutual TLS the ACL can ask for both: the api's password with a certificate made
    out to "viewer" matches no subject, so its targets are dropped."""
    need_cryptography()
    endpoint, ca, config, certificates = mtls_router(tmp_path, secrets_dir, ["api", "viewer"])
    router = open_session(config)
    heard = Samples()
    try:
        with (
            zenoh.open(
                mtls_client(endpoint, secrets_dir, ca, "viewer", certificates["viewer"])
            ) as viewer,
            zenoh.open(mtls_client(endpoint, secrets_dir, ca, "api", certificates["api"])) as api,
            zenoh.open(
                mtls_client(endpoint, secrets_dir, ca, "api", certificates["viewer"])
            ) as impostor,
        ):
            subscriber = viewer.declare_subscriber("railstep/**", heard)

            def delivered() -> bool:
                impostor.put("railstep/target", b"api password, viewer certificate")
                api.put("railstep/target", b"api password, api certificate")
                genuine = ("railstep/target", b"api password, api certificate")
                return heard.wait_for(lambda items: genuine in items, 0.2)

            assert wait_until(delivered)
            # the impostor's puts went first on every round; a last one, then a marker
            impostor.put("railstep/target", b"api password, viewer certificate")
            impostor.put("railstep/log/api", b"impostor marker")
            api.put("railstep/log/api", b"api marker")
            assert heard.wait_for(lambda items: ("railstep/log/api", b"api marker") in items)
            assert b"api password, viewer certificate" not in heard.payloads()
            assert b"impostor marker" not in heard.payloads()
            subscriber.undeclare()
    finally:
        router.close()


def test_the_router_config_keys_are_zenohs():
    """The TLS keys README.md documents exist in zenoh's config (a typo would be refused)."""
    config = zenoh.Config()
    files = ("root_ca_certificate", "listen_certificate", "listen_private_key",
             "connect_certificate", "connect_private_key")  # fmt: skip
    for key in files:
        insert(config, f"transport/link/tls/{key}", "x")
    for key in ("enable_mtls", "verify_name_on_connect"):
        insert(config, f"transport/link/tls/{key}", True)
    with pytest.raises(zenoh.ZError):
        insert(config, "transport/link/tls/root_ca_certificat", "x")
    assert json.loads(config.get_json("transport/link/tls/root_ca_certificate")) == "x"
