"""Writes experiments/scenarios/train_cpu/: hard training scenes made of the `cpu` pool's shapes (cube, cube,
plank, cylinder), laid out apart from the evaluation's hard scenarios (experiments/scenarios/hard/).

Each scene is built in a local frame with the target cube at the origin, then turned by its own angle; training
turns and moves each scene again at random (`scene.sample_scenario_poses`). Gaps between faces are 1 mm."""

import math
import os
import sys

from mjx_grasp.push_grasp import scenarios as S

GAP = 0.001
CUBE, CYL_R, PLANK = 0.05, 0.0225, (0.1, 0.05, 0.025)
OUT = sys.argv[1] if len(sys.argv) > 1 else "experiments/scenarios/train_cpu"
RED, BLUE, GREEN, YELLOW = (1.0, 0.3412, 0.349), (0.3059, 0.4745, 0.6549), (0.349, 0.6314, 0.3098), (0.9294, 0.7882,
                                                                                                      0.2824)

side = CUBE / 2 + GAP + CUBE / 2        # cube beside cube
cyl = CUBE / 2 + GAP + CYL_R            # cylinder beside cube
plank_y = CUBE / 2 + GAP + PLANK[1] / 2  # flat plank (long along x) beside a cube's y face
wall_y = CUBE / 2 + GAP + PLANK[2] / 2   # plank on its long edge (a wall along x) beside a cube's y face


# (name, description, turn, [(shape, rgb, (x, y, z), (rx, ry, rz_local), target)])
SCENES = [
    ("train_01_three_walls", "target cube walled on +x by a cube, on -x by the cylinder and on +y by a flat plank",
     0.5, [("cube", RED, (0, 0, 0.025), (0, 0, 0), True), ("cube", BLUE, (side, 0, 0.025), (0, 0, 0), False),
           ("cylinder", GREEN, (-cyl, 0, 0.025), (0, 0, 0), False),
           ("plank", YELLOW, (0.0, plank_y, 0.0125), (0, 0, 0), False)]),
    ("train_02_row_and_plank", "target cube in a row between a cube and the cylinder, a flat plank along its -y side",
     -0.8, [("cube", RED, (0, 0, 0.025), (0, 0, 0), True), ("cube", BLUE, (side, 0, 0.025), (0, 0, 0), False),
            ("cylinder", GREEN, (-cyl, 0, 0.025), (0, 0, 0), False),
            ("plank", YELLOW, (0.01, -plank_y, 0.0125), (0, 0, 0), False)]),
    ("train_03_plank_bridge", "a flat plank lies across the target cube and the cylinder beside it",
     1.9, [("cube", RED, (0, 0, 0.025), (0, 0, 0), True), ("cylinder", GREEN, (cyl, 0, 0.025), (0, 0, 0), False),
           ("plank", YELLOW, (cyl / 2, 0, 0.05 + 0.0125 + GAP), (0, 0, 0), False),
           ("cube", BLUE, (0, -side, 0.025), (0, 0, 0), False)]),
    ("train_04_plank_wall", "target cube against a plank standing on its long edge, a cube and the cylinder at its "
     "sides", 2.6, [("cube", RED, (0, 0, 0.025), (0, 0, 0), True),
                    ("plank", YELLOW, (0.0, wall_y, 0.025), (math.pi / 2, 0, 0), False),
                    ("cube", BLUE, (side, 0, 0.025), (0, 0, 0), False),
                    ("cylinder", GREEN, (-cyl, 0, 0.025), (0, 0, 0), False)]),
    ("train_05_corner_pair", "target cube in the corner of an L of a cube and a plank standing on edge; the cylinder "
     "against the other cube", -2.2, [("cube", RED, (0, 0, 0.025), (0, 0, 0), True),
                                      ("cube", BLUE, (0, side, 0.025), (0, 0, 0), False),
                                      ("plank", YELLOW, (-CUBE / 2 - GAP - PLANK[2] / 2, 0.025, 0.025),
                                       S.yawed((math.pi / 2, 0, 0), math.pi / 2), False),
                                      ("cylinder", GREEN, (cyl, side, 0.025), (0, 0, 0), False)]),
    ("train_06_cylinder_target", "the cylinder is the target, walled by two cubes and a flat plank",
     0.2, [("cylinder", RED, (0, 0, 0.025), (0, 0, 0), True), ("cube", BLUE, (cyl, 0, 0.025), (0, 0, 0), False),
           ("cube", GREEN, (-cyl, 0, 0.025), (0, 0, 0), False),
           ("plank", YELLOW, (0.0, plank_y, 0.0125), (0, 0, 0), False)]),
]


if __name__ == "__main__":
  os.makedirs(OUT, exist_ok=True)
  for name, description, angle, objs in SCENES:
    scenario = S.laid_out(name, [S.ScenarioObject(*o) for o in objs], angle)
    S.save_scenario(os.path.join(OUT, f"{name}.json"), scenario)
    print(name, "ok")
