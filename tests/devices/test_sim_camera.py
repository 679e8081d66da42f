"""The simulated camera: what the simulator renders, the spot only while the simulated
laser module emits, fresh noise per frame."""

import numpy as np
import pytest

from sheetgauge.devices.laser import LaserModule
from sheetgauge.devices.sim_camera import SimCamera, SimScene
from sheetgauge.devices.sim_serial import SimulatedLaser

SCENE = SimScene(station="small", part="small", thickness_mm=2.0, laser_aim_mm=(6.0, -9.0))


@pytest.fixture
def rig(tmp_path):
    with SimulatedLaser(link_dir=tmp_path) as sim:
        yield sim, LaserModule(sim.url, timeout_s=0.5), SimCamera(SCENE, laser=sim, keep_truth=True)


def test_frames_are_the_simulators_render_with_fresh_noise(rig):
    sim, laser, cam = rig
    a, b = cam.grab(), cam.grab()
    assert a.shape == (480, 640) and a.dtype == np.uint8
    assert np.any(a != b)  # new noise each frame
    st, part = cam.station, SCENE.sim_part()
    ref, truth = st.render_part(part, seed=SCENE.seed * 1_000_003 + 2, **SCENE.placement(st))
    d = np.abs(ref.astype(int) - b.astype(int))
    # the cached radiance is the simulator's: at most a 1-grey rounding step on few pixels
    assert d.max() <= 1 and (d > 0).mean() < 0.01
    assert cam.last_truth.dimensions == truth.dimensions


def test_the_spot_appears_only_while_the_module_emits(rig):
    sim, laser, cam = rig
    off = cam.grab()
    laser.on()
    on = cam.grab()
    laser.off()
    again = cam.grab()
    t = cam.last_laser_truth
    assert t is not None and t.surface == "top" and abs(t.height_mm - 2.0) < 1e-9
    x, y = (int(round(v)) for v in t.spot_px)
    assert int(on[y, x]) - int(off[y, x]) > 80  # a bright spot on the dark part
    assert abs(int(again[y, x]) - int(off[y, x])) < 20


def test_gauge_block_lies_under_the_beam_at_any_height(rig):
    sim, laser, cam = rig
    laser.on(ttl_s=30)
    for h in (0.0, 7.5, 15.0):
        cam.set_scene(SCENE.with_(part="gauge", thickness_mm=h))
        cam.grab()
        t = cam.last_laser_truth
        assert abs(t.height_mm - h) < 1e-9 and t.surface == ("plane" if h == 0 else "top")
    laser.off()


def test_scene_fields_are_checked():
    with pytest.raises(ValueError, match="unknown simulated-scene fields"):
        SimScene.from_dict({"colour": 1})
    with pytest.raises(ValueError, match="station"):
        SimScene.from_dict({"station": "huge"})
    assert SimScene.from_dict({"offset_mm": [1, 2]}).offset_mm == (1, 2)
