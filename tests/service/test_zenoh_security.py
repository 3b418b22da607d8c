"""The daemon's zenoh session with TLS and user/password authentication, from its configuration
(zenoh's own JSON5 file, ``[zenoh] config_file``), on loopback with certificates made here.

A router (the ``router_config`` that ``tacguide zenoh-router`` opens) listens on tls/127.0.0.1
with a certificate signed by our CA and a user/password dictionary. Judged against what the
router lets through: an authorised client's map reaches the daemon's bridge point for point; a
client that trusts another CA, or gives a wrong password, or none, gets no session, and
explain_refusal says which of the two it was (checked against an independent TLS handshake by
Python's ssl module) without naming the password. In flight (processes): a daemon with a wrong
password logs why and flies its mission all the same."""

from __future__ import annotations

import json
import socket
import ssl
import time

import numpy as np
import pytest
import zenoh

from guidance.map_layers import LayerConfig
from protocol.pointcloud import encode_pointcloud2
from service.zenoh_bridge import MapSubscription, ZenohBridge
from service.zenoh_session import (
    ZenohConfigError,
    ZenohSettings,
    explain_refusal,
    router_config,
    settings_config,
)
from tests.service.test_daemon_process import free_port, stop_all
from tests.service.zenoh_fixtures import certificates, json5

pytestmark = pytest.mark.network

USER, PASSWORD = "uav1", "correct horse battery"


@pytest.fixture(scope="module")
def router(tmp_path_factory):
    """A TLS + user/password router on 127.0.0.1, in this process: (port, certs, folder)."""
    folder = tmp_path_factory.mktemp("zenoh_tls")
    certs = certificates(folder)
    (folder / "users.txt").write_text(f"{USER}:{PASSWORD}\npublisher:pub-secret\n")
    cfg_file = json5(folder / "router.json5", {"transport": {
        "link": {"tls": {"listen_certificate": "server.pem", "listen_private_key": "server.key"}},
        "auth": {"usrpwd": {"dictionary_file": "users.txt"}}}})  # relative: from the file's folder
    port = free_port()
    session = zenoh.open(router_config([f"tls/127.0.0.1:{port}"], cfg_file))
    yield port, certs, folder
    session.close()


def client_settings(folder, port, name, *, ca, user=USER, password=PASSWORD) -> ZenohSettings:
    conf = {"transport": {"link": {"tls": {"root_ca_certificate": str(ca)}}}}
    if user is not None:
        conf["transport"]["auth"] = {"usrpwd": {"user": user, "password": password}}
    return ZenohSettings(mode="client", connect=(f"tls/127.0.0.1:{port}",), listen=(),
                         config_file=json5(folder / f"{name}.json5", conf))


def wait_until(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_tls_and_password_let_an_authorised_map_through(router):
    port, certs, folder = router
    got = []
    sub = MapSubscription("tacguide/s/map/replace", LayerConfig("replace"))
    bridge = ZenohBridge(client_settings(folder, port, "daemon", ca=certs.ca), "s", [sub],
                         on_map=got.append)
    pub_settings = client_settings(folder, port, "pub", ca=certs.ca, user="publisher",
                                   password="pub-secret")
    points = np.random.default_rng(13).uniform(-2, 2, (500, 3)).astype(np.float32)
    with bridge:
        assert bridge.ready.wait(10), bridge.stats.open_error
        with zenoh.open(settings_config(pub_settings)) as pub:
            p = pub.declare_publisher("tacguide/s/map/replace")
            assert wait_until(lambda: p.matching_status.matching, 5.0)
            p.put(encode_pointcloud2(points))
            assert wait_until(lambda: got, 5.0)
        assert bridge.stats.routers == 1 or bridge.connected
    assert got[0].error is None
    np.testing.assert_array_equal(got[0].cloud.points.astype(np.float32), points)


def _handshake_error(port: int, ca) -> str | None:
    """The independent reference: Python's own TLS client against the router."""
    ctx = ssl.create_default_context(cafile=str(ca))
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=2) as s:
            with ctx.wrap_socket(s, server_hostname="127.0.0.1"):
                return None
    except ssl.SSLCertVerificationError as exc:
        return exc.verify_message


@pytest.mark.parametrize("case", ["untrusted_ca", "wrong_password", "no_password"])
def test_a_refused_session_is_explained(router, case):
    port, certs, folder = router
    kw = {"untrusted_ca": dict(ca=certs.other_ca), "wrong_password": dict(
        ca=certs.ca, password="guess"), "no_password": dict(ca=certs.ca, user=None)}[case]
    settings = client_settings(folder, port, case, **kw)
    bridge = ZenohBridge(settings, "s", [])
    with bridge:
        assert wait_until(lambda: bridge.stats.open_attempts >= 2, 5.0)
        assert not bridge.ready.is_set()  # the router let nothing through
    why = explain_refusal(settings_config(settings))
    assert f"tls/127.0.0.1:{port}" in why and "guess" not in why and PASSWORD not in why
    if case == "untrusted_ca":
        reference = _handshake_error(port, certs.other_ca)
        assert reference and "not trusted" in why and reference in why
    else:
        assert _handshake_error(port, certs.ca) is None  # TLS itself is fine
        assert ("user 'uav1' not accepted" in why) == (case == "wrong_password")
        assert ("require user/password" in why) == (case == "no_password")


def test_nothing_listening_is_said_so():
    port = free_port()
    cfg = settings_config(ZenohSettings(mode="client", connect=(f"tcp/127.0.0.1:{port}",),
                                        listen=()))
    assert "nothing answers" in explain_refusal(cfg, timeout=0.5)


def test_files_named_by_the_json5_are_checked_and_found_from_its_folder(tmp_path):
    certs = certificates(tmp_path / "c")
    good = json5(tmp_path / "c" / "ok.json5", {"transport": {"link": {"tls": {
        "root_ca_certificate": "ca.pem"}}}})
    cfg = settings_config(ZenohSettings(mode="client", connect=("tls/127.0.0.1:1",), listen=(),
                                        config_file=good))
    tls = json.loads(str(cfg))["transport"]["link"]["tls"]
    assert tls["root_ca_certificate"] == str(certs.ca.resolve())
    bad = json5(tmp_path / "bad.json5", {"transport": {"link": {"tls": {
        "root_ca_certificate": "missing.pem"}}}})
    with pytest.raises(ZenohConfigError, match=r"transport\.link\.tls\.root_ca_certificate "
                                               r"'missing.pem' is not a file"):
        settings_config(ZenohSettings(mode="client", connect=("tls/127.0.0.1:1",), listen=(),
                                      config_file=bad))


@pytest.mark.slow
def test_a_daemon_with_a_wrong_password_says_why_and_flies_all_the_same(tmp_path):
    """The router as a process (``tacguide zenoh-router --config``), TLS and user/password;
    the daemon trusts its CA but gives a wrong password: ``zenoh_refused`` names the user and
    the cause (never the password), and the mission is flown to the goal on the world alone."""
    from tests.service.test_daemon_process import HIDDEN, Proc, events
    from tests.service.zenoh_fixtures import Router

    certs = certificates(tmp_path / "c")
    (tmp_path / "c" / "users.txt").write_text(f"{USER}:{PASSWORD}\n")
    router_file = json5(tmp_path / "c" / "router.json5", {"transport": {
        "link": {"tls": {"listen_certificate": "server.pem", "listen_private_key": "server.key"}},
        "auth": {"usrpwd": {"dictionary_file": "users.txt"}}}})
    wrong = "not-" + PASSWORD.replace(" ", "-")
    daemon_file = json5(tmp_path / "daemon.json5", {"transport": {
        "link": {"tls": {"root_ca_certificate": str(certs.ca)}},
        "auth": {"usrpwd": {"user": USER, "password": wrong}}}})
    zport, port = free_port(), free_port()
    toml = tmp_path / "d.toml"
    toml.write_text(f'[zenoh]\nenabled = true\nmode = "client"\nvehicle = "sec"\n'
                    f'connect = ["tls/127.0.0.1:{zport}"]\nconfig_file = "{daemon_file}"\n')
    router = Router(zport, router_file, endpoint=f"tls/127.0.0.1:{zport}")
    sitl = Proc(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = None
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = Proc(["run", "--world", "lwall_cage", "--goal", ",".join(map(str, HIDDEN)),
                       "--mavlink", f"udpout:127.0.0.1:{port}", "--config", str(toml)])
        refused = events(daemon.wait_for(lambda s: (e := events(s)) is not None and
                                         e.get("event") == "zenoh_refused", 30.0))
        assert f"user '{USER}' not accepted" in refused["reason"], refused
        daemon.wait_mission_done(90.0)
        line = sitl.wait_for(lambda s: "collisions=" in s, 5.0)
        assert "collisions=0" in line
    finally:
        stop_all(daemon, sitl)
        router.stop()
    daemon.drain()
    log = "\n".join(daemon.all)
    assert wrong not in log and PASSWORD not in log
    assert not any(e and e.get("event") == "zenoh_session" and e.get("open")
                   for e in map(events, daemon.all))
