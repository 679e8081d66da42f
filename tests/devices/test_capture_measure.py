"""End to end at the station: the simulated laser module (over pyserial) and the
simulated camera -> laser calibration on gauge blocks -> capture -> thickness from the
spot -> measure_part -> the simulated part's true dimensions.

Tolerance: 0.01 mm, the measurement benchmark's accuracy goal for parts up to 5 mm thick
(benchmarks/bench_measurement.py). The camera model is the simulator's own, so what is
tested is the station chain (frames, laser thickness, thickness correction), not the
camera calibration.
"""

import numpy as np
import pytest

from sheetgauge.core.thickness import LaserCalibration, locate_laser_spot
from sheetgauge.devices.laser import LaserModule
from sheetgauge.devices.laser_calibration import thickness_from_spot
from sheetgauge.devices.sim_camera import SimCamera, SimScene
from sheetgauge.devices.sim_serial import SimulatedLaser
from sheetgauge.devices.station import Station

TOL_MM = 0.01


def _station(tmp_path, scene):
    sim = SimulatedLaser(link_dir=tmp_path).start()
    cam = SimCamera(scene, laser=sim, keep_truth=True)
    return sim, cam, Station("e2e", cam, LaserModule(sim.url, timeout_s=0.5))


def _laser_record(station, cam, scene, heights):
    spots = []
    for h in heights:
        cam.set_scene(scene.with_(part="gauge", thickness_mm=h))
        spots.append(locate_laser_spot(station.capture().spot).center_px)
    cam.set_scene(scene)
    return {"id": "0" * 32, **LaserCalibration.fit(np.array(spots), heights).to_dict()}


def _match_circles(result: dict, truth):
    circles = result["features"]["circles"]
    out = {}
    for c in truth.circles:
        d = [np.hypot(*(np.array(m["center"]) - np.array(c.center_mm))) for m in circles]
        k = int(np.argmin(d))
        assert d[k] < 1.0, f"hole {c.name} not found near {c.center_mm}"
        out[c.name] = circles[k]
    return out


def _capture_and_measure(tmp_path, scene, heights):
    from sheetgauge.core.pipeline import measure_part

    sim, cam, station = _station(tmp_path, scene)
    try:
        rec = _laser_record(station, cam, scene, heights)
        frames = station.capture()
        assert frames.spot is not None and not sim.emitting
        truth = cam.last_truth
        st = thickness_from_spot(frames.spot, frames.backlit, rec)
        result = measure_part(frames.backlit, camera=truth.camera(), plane=truth.plane(),
                              thickness_mm=st.thickness_mm).to_dict()
        return st, truth, result
    finally:
        station.close()


def test_small_station_capture_measures_the_true_part(tmp_path):
    scene = SimScene(station="small", image_size=(640, 480), mm_per_px=0.15, part="small", thickness_mm=3.0,
                     offset_mm=(2.0, -1.5), rotation_deg=3.0, laser_aim_mm=(6.0, -9.0))
    st, truth, result = _capture_and_measure(tmp_path, scene, [0.0, 4.0, 8.0])
    assert abs(st.thickness_mm - 3.0) < 0.02
    holes = _match_circles(result, truth)
    assert abs(holes["A"]["diameter"] - truth.circle("A").diameter_mm) < TOL_MM
    centre_err = np.hypot(*(np.array(holes["A"]["center"]) - np.array(truth.circle("A").center_mm)))
    assert centre_err < TOL_MM


@pytest.mark.slow
def test_full_station_capture_measures_paper_part_hole_distances(tmp_path):
    scene = SimScene(thickness_mm=3.0)  # the default station: paper 000's set-up
    st, truth, result = _capture_and_measure(tmp_path, scene, [0.0, 5.0, 10.0])
    assert abs(st.thickness_mm - 3.0) < 0.03
    holes = _match_circles(result, truth)
    for name in ("A", "C", "F", "O"):
        assert abs(holes[name]["diameter"] - truth.circle(name).diameter_mm) < TOL_MM, name
    for a, b in (("A", "B"), ("C", "D"), ("C", "E"), ("F", "H")):
        measured = np.hypot(*(np.array(holes[a]["center"]) - np.array(holes[b]["center"])))
        true = np.hypot(*(np.array(truth.circle(a).center_mm) - np.array(truth.circle(b).center_mm)))
        assert abs(measured - true) < TOL_MM, (a, b, measured, true)
