"""``tacguide run``'s configuration: every bad input is one line naming the key (or the file)
and exit status 2, before any socket opens; deploy/tacguide.toml is the schema's defaults; flags
override the file; --check-config prints what would be flown."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from service.cli import main
from service.daemon.config import (
    ConfigError,
    DaemonConfig,
    deploy_toml,
    load_config,
    to_toml,
)

REPO = Path(__file__).resolve().parents[2]


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["run", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("text, named", [
    ("[mavlink]\nurl_typo = 'x'\n", "mavlink.url_typo: unknown key"),
    ("[guidance]\nrate_hz = 'fast'\n", "guidance.rate_hz: expected a number"),
    ("[guidance]\nrate_hz = 500.0\n", "guidance.rate_hz: 500.0 is outside 2 .. 50"),
    ("[guidance]\nhorizon = 2.5\n", "guidance.horizon: expected an integer"),
    ("[setpoints]\nkind = 'velocity'\n", "setpoints.kind: expected one of position, attitude"),
    ("[vehicle]\ninertia_kg_m2 = [1.0, 2.0]\n", "vehicle.inertia_kg_m2: expected a list of 3"),
    ("[[mission.waypoints]]\ngoal = [1, 2, -1]\nhold_s = -1\n",
     "mission.waypoints[0].hold_s: -1 is outside 0 .. 3600"),
    ("[pose.vicon]\nforward_to_autopilot = 1\n", "pose.vicon.forward_to_autopilot: expected true"),
    ("[mavlink]\nurl = 'tcp:1.2.3.4:5'\n", "mavlink.url 'tcp:1.2.3.4:5': expected udpout"),
    ("[guidance]\nworld = 'no_such_world'\n", "no_such_world"),
    ("mission = 3\n", "mission: expected a table"),
    ("[log\n", "not valid TOML"),
    ("[guidance]\ncover = 'hidden'\n", "guidance.cover: expected one of auto, wall, sight"),
    ("[[guidance.observers]]\nposition_ned = [1, 2]\n",
     "guidance.observers[0].position_ned: expected a list of 3"),
    ("[[guidance.observers]]\nposition_ned = [1, 2, -1]\nrange_m = -3\n",
     "guidance.observers[0].range_m: -3 is outside 0 .. 100000"),
    ("[[guidance.observers]]\nposition_ned = [1, 2, -1]\nfov_half_angle_deg = 270\n",
     "guidance.observers[0].fov_half_angle_deg: 270 is outside"),
    ("[guidance]\nworld = 'lwall_cage'\ncover = 'sight'\n", "guidance.cover = sight: no "
     "observers to hide from"),
])
def test_each_kind_of_bad_configuration_is_one_line_naming_the_key(tmp_path, capsys, text,
                                                                   named):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run(capsys, "--config", str(f), "--check-config")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("tacguide: error: ") and named in err, err


def test_a_missing_or_unreadable_file_is_named(tmp_path, capsys):
    code, _, err = run(capsys, "--config", str(tmp_path / "absent.toml"), "--check-config")
    assert code == 2 and "absent.toml: cannot read the configuration" in err
    d = tmp_path / "a_directory.toml"
    d.mkdir()
    code, _, err = run(capsys, "--config", str(d), "--check-config")
    assert code == 2 and "a_directory.toml: cannot read" in err


@pytest.mark.parametrize("argv, named", [
    (["--goal", "1,2"], "--goal '1,2': expected three numbers"),
    (["--goal", "100,2,-1"], "outside the world"),
    (["--pose", "gps"], "--pose 'gps': expected odometry or vicon"),
    (["--pose", "vicon:udpout:127.0.0.1:5"], "pose.vicon.url"),
    (["--signing-key", "/nonexistent/key"], "signing key file"),
    (["--zenoh-connect", "carrier-pigeon"], "zenoh"),
    (["--observer", "1,2"], "--observer: expected N,E,D or N,E,D,RANGE"),
    (["--observer", "1,2,-1,-5"], "--observer '1,2,-1,-5': observer range"),
    (["--cover", "both"], "guidance.cover = both: no observers to hide from"),
])
def test_bad_flags_are_named_too(capsys, argv, named):
    code, _, err = run(capsys, *argv, "--check-config")
    assert code == 2 and named in err, err


def test_deploy_file_is_the_schema_written_out():
    text = (REPO / "deploy" / "tacguide.toml").read_text()
    assert text == deploy_toml(), "regenerate: python -m service.daemon.config > deploy/..."
    assert load_config(REPO / "deploy" / "tacguide.toml") == DaemonConfig()


def test_check_config_prints_the_effective_configuration_flags_over_file(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[guidance]\nrate_hz = 20.0\ncover = 'none'\n[setpoints]\nkind = 'attitude'\n")
    code, out, _ = run(capsys, "--config", str(f), "--setpoint", "position", "--goal",
                       "7,2,-1", "--check-config")
    assert code == 0
    eff = tomllib.loads(out)
    assert eff["guidance"]["rate_hz"] == 20.0 and eff["guidance"]["cover"] == "none"  # file
    assert eff["setpoints"]["kind"] == "position"  # the flag wins
    assert eff["mission"]["waypoints"] == [{"goal": [7.0, 2.0, -1.0], "hold_s": 0.0}]
    assert to_toml(load_config(None)) == to_toml(DaemonConfig())


def test_the_vehicle_defaults_are_the_sitl_airframe_file():
    from common.vehicle import load_vehicle

    v, f450 = DaemonConfig().vehicle, load_vehicle("f450")
    assert v.mass_kg == f450.mass and v.collision_radius_m == f450.collision_radius
    assert v.hover_thrust == pytest.approx(f450.hover_thrust_fraction, abs=1e-4)
    with pytest.raises(ConfigError, match="vehicle.mass_kg"):
        load_config_text("[vehicle]\nmass_kg = 0.0\n")


def load_config_text(text: str):
    from service.daemon.config import DaemonConfig as C
    from service.daemon.config import _section

    return _section("", C, tomllib.loads(text))


def test_observers_from_flags_file_or_world_and_the_cover_they_imply(tmp_path, capsys):
    """--observer replaces the file's, the file's replace the world's, and ``auto`` cover is
    sight with observers, else wall (issue 14)."""
    import numpy as np

    from common.world import load_world
    from guidance.planner import CoverMode
    from service.commands.run import check_cover, effective_config
    from service.daemon.build import cover_mode, stack_settings

    code, out, _ = run(capsys, "--observer", "11,1,-1.5,8", "--observer", "3,5,-1",
                       "--check-config")
    assert code == 0
    obs = tomllib.loads(out)["guidance"]["observers"]
    assert [o["position_ned"] for o in obs] == [[11.0, 1.0, -1.5], [3.0, 5.0, -1.0]]
    assert [o["range_m"] for o in obs] == [8.0, 0.0]  # 0: unlimited

    f = tmp_path / "o.toml"
    f.write_text("[guidance]\nworld = 'lwall_watched'\n[[guidance.observers]]\n"
                 "position_ned = [2.0, 1.0, -1.0]\nfov_direction_ned = [0.0, 3.0, 0.0]\n"
                 "fov_half_angle_deg = 30.0\nname = 'door'\n")

    class Args:  # what argparse gives with no flags but --config
        config, mavlink, pose, world, signing_key, log_dir, setpoint, cover = (str(f),) + \
            (None,) * 7
        at_end = goal = live = zenoh_connect = zenoh_listen = map_key = vehicle = None
        observer: list = []

    cfg = effective_config(Args)
    world = load_world("lwall_watched")
    (o,) = check_cover(cfg, world)  # the file's observer, not the world's
    np.testing.assert_allclose(o.fov_direction, [0, 1, 0])
    assert o.fov_half_angle == np.radians(30.0) and o.range is None and o.name == "door"
    assert cover_mode(cfg, (o,)) is CoverMode.SIGHT
    assert stack_settings(cfg, (o,)).cover is CoverMode.SIGHT
    Args.config = None
    cfg = effective_config(Args)
    assert check_cover(cfg, load_world("lwall_cage")) == ()
    assert cover_mode(cfg, ()) is CoverMode.WALL
    from dataclasses import replace

    world_obs = check_cover(replace(cfg, guidance=replace(cfg.guidance, world="lwall_watched")),
                            world)
    assert world_obs == world.observers  # none configured: the world's
