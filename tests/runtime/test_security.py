"""Zenoh security as shipped in configs/zenoh/: loopback-only defaults, and for runs across machines
TLS (certificates from scripts/make_certs.sh), user/password authentication and access control.

The integration tests load the shipped JSON5 files, rewrite only their relative paths (Zenoh resolves
them against the working directory) to the certificates generated into tmp_path, and open a real
router and real clients over tls/127.0.0.1 through runtime.zenoh_config.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from runtime.zenoh_config import client_config, default_endpoint, router_config

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs" / "zenoh"
CREDENTIALS = CONFIGS / "credentials.txt"

needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl CLI not installed")


def passwords() -> dict[str, str]:
    users = {}
    for line in CREDENTIALS.read_text().splitlines():
        if line.strip():
            user, _, password = line.partition(":")
            users[user.strip()] = password.strip()
    return users


def localized(
    name: str,
    certs: Path,
    dest: Path,
    *,
    user: str | None = None,
    password: str | None = None,
    mtls: bool = False,
) -> Path:
    """The shipped config `name` with absolute paths, optionally other credentials or mTLS on."""
    text = (CONFIGS / name).read_text()
    assert '"certs/' in text
    text = text.replace('"certs/', f'"{certs}/')
    text = text.replace('"configs/zenoh/credentials.txt"', json.dumps(str(CREDENTIALS)))
    if user is not None:
        text, n = re.subn(r'\buser: "[^"]*"', f"user: {json.dumps(user)}", text)
        assert n == 1
    if password is not None:
        text, n = re.subn(r'\bpassword: "[^"]*"', f"password: {json.dumps(password)}", text)
        assert n == 1
    if mtls:
        if "router" in name:
            text, n = re.subn(r"\benable_mtls: false", "enable_mtls: true", text)
        else:  # the actor file ships the mTLS lines commented out
            text, n = re.subn(r"// (enable_mtls|connect_certificate|connect_private_key):", r"\1:", text)
        assert n >= 1
    out = dest / f"{name}.{user}.{password}.{mtls}.json5"
    out.write_text(text)
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def until(pred, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


class Inbox:
    def __init__(self) -> None:
        self.samples: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def keys(self) -> list[str]:
        with self._lock:
            return [k for k, _ in self.samples]


# --- defaults: loopback only -------------------------------------------------------------------------


def test_default_router_and_client_configs_are_loopback_only():
    router = router_config([default_endpoint()])
    assert json.loads(router.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(router.get_json("scouting/multicast/enabled")) is False
    assert json.loads(router.get_json("mode")) == "router"

    client = client_config([default_endpoint()])
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("scouting/multicast/enabled")) is False
    assert json.loads(client.get_json("scouting/gossip/enabled")) is False


def test_secure_files_leave_endpoints_and_scouting_to_the_cli():
    """The files hold no mode, endpoints or scouting, so router_config/client_config decide those:
    a secure router listens only where --listen says, with multicast scouting still off."""
    for name in ("router-secure.json5", "actor-secure.json5"):
        d = json.loads(str(zenoh.Config.from_file(str(CONFIGS / name))))
        assert d["connect"]["endpoints"] == []
        assert d["scouting"]["multicast"]["enabled"] is None  # unset: the builders turn it off
    router = router_config(["tls/0.0.0.0:7447"], file=CONFIGS / "router-secure.json5")
    assert json.loads(router.get_json("listen/endpoints")) == ["tls/0.0.0.0:7447"]
    assert json.loads(router.get_json("scouting/multicast/enabled")) is False
    assert json.loads(router.get_json("access_control/enabled")) is True
    client = client_config(["tls/robot-1:7447"], file=CONFIGS / "actor-secure.json5")
    assert json.loads(client.get_json("transport/auth/usrpwd/user")) == "actor"
    assert json.loads(client.get_json("listen/endpoints")) == []


def test_shipped_actor_password_is_in_the_dictionary():
    client = json.loads(str(zenoh.Config.from_file(str(CONFIGS / "actor-secure.json5"))))
    usrpwd = client["transport"]["auth"]["usrpwd"]
    assert passwords()[usrpwd["user"]] == usrpwd["password"]
    assert {"actor", "sim", "recorder"} <= passwords().keys()


# --- certificates ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl CLI not installed")
    out = tmp_path_factory.mktemp("certs")
    subprocess.run(
        ["bash", str(ROOT / "scripts" / "make_certs.sh"), str(out), "robot-1", "10.1.2.3"],
        check=True,
        capture_output=True,
        timeout=60,
    )
    return out


@needs_openssl
def test_make_certs_issues_a_ca_and_a_server_certificate_with_sans(certs):
    def text(name: str) -> str:
        return subprocess.run(
            ["openssl", "x509", "-in", str(certs / name), "-noout", "-text"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout

    ca = text("ca.pem")
    assert "Version: 3" in ca and "CA:TRUE" in ca
    server = text("server.pem")
    assert "CA:FALSE" in server and "TLS Web Server Authentication" in server
    for san in ("DNS:localhost", "IP Address:127.0.0.1", "DNS:robot-1", "IP Address:10.1.2.3"):
        assert san in server
    assert "TLS Web Client Authentication" in text("client.pem")
    for name in ("server.pem", "client.pem"):
        subprocess.run(
            ["openssl", "verify", "-CAfile", str(certs / "ca.pem"), str(certs / name)],
            check=True,
            capture_output=True,
        )
    assert (certs / "ca-key.pem").stat().st_mode & 0o077 == 0


# --- a secure router over TLS ------------------------------------------------------------------------


@pytest.fixture
def secure(certs, tmp_path):
    """Open a router from the shipped router-secure.json5; yield a client factory for it."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(router_config([endpoint], file=localized("router-secure.json5", certs, tmp_path)))
    opened: list[zenoh.Session] = [router]

    def client(user: str | None = None, password: str | None = None) -> zenoh.Session:
        if user is not None and password is None:
            password = passwords()[user]
        file = localized("actor-secure.json5", certs, tmp_path, user=user, password=password)
        session = zenoh.open(client_config([endpoint], file=file))
        opened.append(session)
        return session

    client.router = router
    client.endpoint = endpoint
    yield client
    for session in reversed(opened):
        session.close()


def wait_subscribed(publisher: zenoh.Session, inbox: Inbox, key: str) -> None:
    """Publish on `key` until the subscriber's declaration has reached the router and it arrives."""
    assert until(lambda: publisher.put(key, b"ready") or key in inbox.keys()), f"{key} never arrived"


@pytest.mark.integration
@needs_openssl
def test_authenticated_clients_round_trip_through_the_tls_router(secure):
    a, b = secure(), secure()  # the shipped actor credentials
    assert secure.router.info.zid() in a.info.routers_zid()
    inbox = Inbox()
    a.declare_subscriber("demo/**", inbox)
    wait_subscribed(b, inbox, "demo/ready")
    b.put("demo/count", b"42")
    assert until(lambda: ("demo/count", b"42") in inbox.samples)


@pytest.mark.integration
@needs_openssl
@pytest.mark.parametrize(
    ("user", "password"),
    [("actor", "wrong-password"), ("nobody", "change-me-actor"), ("recorder", "change-me-actor")],
)
def test_wrong_credentials_are_refused(secure, user, password):
    """The router closes the session during the handshake; a client (connect timeout 0 and
    exit_on_failure by default in client mode) then fails to open."""
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        secure(user, password)


@pytest.mark.integration
@needs_openssl
def test_client_without_credentials_is_refused(secure, certs, tmp_path):
    anonymous = tmp_path / "anonymous.json5"
    anonymous.write_text(
        json.dumps({"transport": {"link": {"tls": {"root_ca_certificate": str(certs / "ca.pem")}}}})
    )
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(client_config([secure.endpoint], file=anonymous))


@pytest.mark.integration
@needs_openssl
def test_plain_tcp_is_refused_by_the_secure_router(certs, tmp_path):
    with pytest.raises(zenoh.ZError, match="Unsupported protocol"):
        zenoh.open(
            router_config(
                [f"tcp/127.0.0.1:{free_port()}"], file=localized("router-secure.json5", certs, tmp_path)
            )
        )


@pytest.mark.integration
@needs_openssl
def test_access_control_keeps_truth_from_actors(secure):
    actor, other, sim, recorder = secure("actor"), secure("actor"), secure("sim"), secure("recorder")
    actor_truth, actor_all, recorder_truth = Inbox(), Inbox(), Inbox()
    actor.declare_subscriber("truth/**", actor_truth)
    actor.declare_subscriber("**", actor_all)  # a wider subscription does not let truth through either
    recorder.declare_subscriber("truth/**", recorder_truth)
    recorder.declare_subscriber("demo/**", recorder_truth)
    wait_subscribed(sim, actor_all, "demo/ready")
    wait_subscribed(sim, recorder_truth, "demo/ready")

    # The simulator writes truth: the recorder reads it, the actor does not.
    sim.put("truth/pose", b"sim")
    other.put("truth/pose", b"forged")  # an actor may not write truth: the router drops it
    sim.put("demo/after", b"sim")  # same route as the truth sample, so it arrives after it
    other.put("demo/after", b"other")
    assert until(
        lambda: (
            actor_all.samples.count(("demo/after", b"sim")) == 1
            and ("demo/after", b"other") in actor_all.samples
        )
    )
    assert until(
        lambda: (
            ("demo/after", b"other") in recorder_truth.samples
            and ("demo/after", b"sim") in recorder_truth.samples
        )
    )
    assert ("truth/pose", b"sim") in recorder_truth.samples
    assert ("truth/pose", b"forged") not in recorder_truth.samples
    assert actor_truth.samples == []
    assert not [k for k in actor_all.keys() if k.startswith("truth/")]
    # The supervisor's session inside the router is not subject to the rules.
    router_inbox = Inbox()
    secure.router.declare_subscriber("truth/**", router_inbox)
    assert until(lambda: sim.put("truth/pose", b"sim2") or ("truth/pose", b"sim2") in router_inbox.samples)


@pytest.mark.integration
@needs_openssl
def test_mutual_tls_with_the_generated_client_certificate(certs, tmp_path):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(
        router_config([endpoint], file=localized("router-secure.json5", certs, tmp_path, mtls=True))
    )
    try:
        with pytest.raises(zenoh.ZError, match="Unable to connect"):  # no client certificate
            zenoh.open(client_config([endpoint], file=localized("actor-secure.json5", certs, tmp_path)))
        client = zenoh.open(
            client_config([endpoint], file=localized("actor-secure.json5", certs, tmp_path, mtls=True))
        )
        assert router.info.zid() in client.info.routers_zid()
        client.close()
    finally:
        router.close()
