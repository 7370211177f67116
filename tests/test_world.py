"""The step as built in pybullet: a rounded top edge with its own friction, or a sharp one."""

import pybullet as pb
import pytest

from services.sim.scene import Scene
from services.sim.world import build_scene


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_the_step_edge_is_a_round_of_its_own_friction(direction):
    scene = Scene(kind="step", step_height=0.1, direction=direction, edge_radius=0.01, edge_friction=0.6)
    c = pb.connect(pb.DIRECT)
    try:
        ids = build_scene(scene, c)
        assert pb.getDynamicsInfo(ids["step_edge"], -1, physicsClientId=c)[1] == pytest.approx(0.6)
        assert pb.getDynamicsInfo(ids["step"], -1, physicsClientId=c)[1] == pytest.approx(scene.step_friction)
        (x, _, z), _ = pb.getBasePositionAndOrientation(ids["step_edge"], physicsClientId=c)
        assert x == pytest.approx(scene.sign * (scene.step_distance + 0.01)) and z == pytest.approx(0.09)
        # a ray down just in front of the face's top misses; one down through the round hits below the top
        face = scene.sign * scene.step_distance
        for dx, want in ((-0.001, None), (0.002, (0.09, 0.1)), (0.02, (0.1, 0.1))):
            hit = pb.rayTest([face + scene.sign * dx, 0, 0.3], [face + scene.sign * dx, 0, 0.05], physicsClientId=c)[0]
            if want is None:
                assert hit[0] == -1
            else:
                assert want[0] - 1e-6 <= hit[3][2] <= want[1] + 1e-6
    finally:
        pb.disconnect(physicsClientId=c)


def test_a_sharp_edge_has_no_round():
    c = pb.connect(pb.DIRECT)
    try:
        assert set(build_scene(Scene(kind="step", edge_radius=0.0), c)) == {"floor", "step"}
    finally:
        pb.disconnect(physicsClientId=c)
