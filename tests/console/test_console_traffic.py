"""What the console sends its browsers: the byte meter against arrays of known size, a new
tab's state, and the robot's decimated meshes."""

from __future__ import annotations

import numpy as np
import pytest

from console.traffic import ByteMeter, state_bytes


@pytest.fixture
def server():
    import viser

    from console.app import free_port

    s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield s
    s.stop()


def test_the_meter_counts_what_is_queued_and_a_new_tab_gets_the_state(server) -> None:
    n = 20_000
    pts = np.random.default_rng(0).uniform(-1, 1, (n, 3)).astype(np.float32)
    _, before = state_bytes(server)
    with ByteMeter(server) as m:
        h = server.scene.add_point_cloud("/c", pts, np.zeros((n, 3), np.uint8))
    # float16 positions (6 B) and uint8 colours (3 B) per point, plus a little metadata
    assert 9 * n <= m.bytes < 9 * n + 2_000 and m.messages <= 3
    _, after = state_bytes(server)
    assert 9 * n <= after - before < 9 * n + 2_000
    with ByteMeter(server) as m2:
        h.position = (0.1, 0.0, 0.0)  # a pose update: no array resent
    assert m2.messages <= 2 and m2.bytes < 500
    with ByteMeter(server) as m3:
        h.remove()
    _, gone = state_bytes(server)
    assert m3.bytes < 500 and gone - before < 500  # a new tab is not sent removed nodes


@pytest.mark.slow
def test_the_robot_is_sent_with_a_fifth_of_its_triangles(server) -> None:
    import yourdfpy

    from console.robot_view import MESH_KEEP, MIN_TRIANGLES, RobotView, simplify_meshes
    from robots.assets import combined_urdf_path

    urdf = yourdfpy.URDF.load(str(combined_urdf_path()), load_meshes=True,
                              build_scene_graph=True)
    full = {k: len(g.faces) for k, g in urdf.scene.geometry.items()}
    colours = {k: np.asarray(g.visual.material.main_color) for k, g in urdf.scene.geometry.items()
               if hasattr(getattr(g, "visual", None), "material")}
    total = simplify_meshes(urdf)
    assert total <= MESH_KEEP * sum(full.values()) + MIN_TRIANGLES * len(full)
    for k, g in urdf.scene.geometry.items():
        assert len(g.faces) <= max(MIN_TRIANGLES, full[k])
        if k in colours:
            assert np.array_equal(g.visual.face_colors[0], colours[k])
    with ByteMeter(server) as light:
        RobotView(server, root="/light")
    with ByteMeter(server) as heavy:
        RobotView(server, root="/heavy", keep=1.0)
    assert heavy.bytes > 3 * light.bytes


@pytest.mark.slow
def test_the_decimated_robot_is_cached_and_a_bad_cache_is_rebuilt(tmp_path, monkeypatch) -> None:
    """A second start reads the decimated meshes from the cache (open3d's decimation is not
    run) and gets the same meshes; a corrupt cache file is decimated again and rewritten."""
    import open3d as o3d
    import yourdfpy

    from console.robot_view import simplify_meshes
    from robots.assets import combined_urdf_path

    def load():
        return yourdfpy.URDF.load(str(combined_urdf_path()), load_meshes=True,
                                  build_scene_graph=True, load_collision_meshes=False,
                                  build_collision_scene_graph=False)

    cold = load()
    total = simplify_meshes(cold, cache_dir=tmp_path)
    (cached,) = tmp_path.glob("visuals-*.npz")
    real = o3d.geometry.TriangleMesh.simplify_quadric_decimation

    def refuse(*a, **k):
        raise AssertionError("decimated although the cache holds the meshes")

    monkeypatch.setattr(o3d.geometry.TriangleMesh, "simplify_quadric_decimation", refuse)
    warm = load()
    assert simplify_meshes(warm, cache_dir=tmp_path) == total
    assert set(warm.scene.geometry) == set(cold.scene.geometry)
    for name, g in cold.scene.geometry.items():
        w = warm.scene.geometry[name]
        assert np.array_equal(w.faces, g.faces) and np.allclose(w.vertices, g.vertices)
        assert np.array_equal(w.visual.face_colors, g.visual.face_colors)

    cached.write_bytes(b"not a zip file")
    calls = []
    monkeypatch.setattr(o3d.geometry.TriangleMesh, "simplify_quadric_decimation",
                        lambda self, n: calls.append(n) or real(self, n))
    assert simplify_meshes(load(), cache_dir=tmp_path) == total
    assert calls and cached.stat().st_size > 1000  # decimated again, and the file rewritten
