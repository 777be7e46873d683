"""Writes experiments/scenarios/train_paper/: training scenes of the `paper` pool's shapes (2 cubes, 2 planks, 2
pillars, 1 cylinder: gpu_run.sh's POOL) in which the target is walled in on all four sides, so that a push has to
open it before a grasp can take it (the scenario oracle checks this: README beside this file). They are laid out
apart from the evaluation's hard scenarios (tests/test_scenarios.py checks that none matches one).

Each scene is built in a local frame with the target at the origin, then turned by its own angle; training turns
and moves each scene again at random (`scene.sample_scenario_poses`). Gaps between faces are 1 mm (but 3.5 mm
between train_p04's cylinder and the pillars, which sit 1 mm from the cubes beside it).

  python docs/results/paper_bank_2026-12-25/make_scenes.py [OUT_DIR]
"""

import math
import os
import sys

from mjx_grasp.push_grasp import scenarios as S

GAP = 0.001
HALF_CUBE, CYL_R, HALF_PLANK_T, HALF_PILLAR_L = 0.025, 0.0225, 0.0125, 0.05
OUT = sys.argv[1] if len(sys.argv) > 1 else "experiments/scenarios/train_paper"
RED, BLUE, GREEN, YELLOW, GREY, BROWN = ((1.0, 0.3412, 0.349), (0.3059, 0.4745, 0.6549), (0.349, 0.6314, 0.3098),
                                         (0.9294, 0.7882, 0.2824), (0.7294, 0.6902, 0.6745), (0.6118, 0.4588, 0.3725))

# Orientations (local euler angles): a pillar lying along x or y (5 cm tall), a plank standing on its long edge
# along x or y (a 5 cm wall), a pillar standing (10 cm).
PILLAR_ALONG_X, PILLAR_ALONG_Y = (0.0, math.pi / 2, 0.0), (math.pi / 2, 0.0, 0.0)
FLAT = (0.0, 0.0, 0.0)
cube_beside = HALF_CUBE + GAP + HALF_CUBE    # centre distance, cube face to cube face (and to a lying pillar's side)
plank_beside = HALF_CUBE + GAP + HALF_PLANK_T  # to a plank standing on edge
cyl_beside = HALF_CUBE + GAP + CYL_R


PLANK_EDGE_ALONG_X = (math.pi / 2, 0.0, 0.0)
PLANK_EDGE_ALONG_Y = S.yawed(PLANK_EDGE_ALONG_X, math.pi / 2)

# (name, description, turn, [(shape, rgb, (x, y, z), local euler, target)])
SCENES = [
    ("train_p01_pillar_walls", "target cube between two pillars lying along x, a cube at +x and the cylinder at -x",
     0.4, [("cube", RED, (0, 0, 0.025), FLAT, True),
           ("pillar", BLUE, (0, cube_beside, 0.025), PILLAR_ALONG_X, False),
           ("pillar", GREEN, (0, -cube_beside, 0.025), PILLAR_ALONG_X, False),
           ("cube", YELLOW, (cube_beside, 0, 0.025), FLAT, False),
           ("cylinder", GREY, (-cyl_beside, 0, 0.025), FLAT, False)]),
    ("train_p02_plank_walls", "target cube between two planks on edge along x, a cube at +x and a standing pillar "
     "at -x", -1.1, [("cube", RED, (0, 0, 0.025), FLAT, True),
                     ("plank", BLUE, (0, plank_beside, 0.025), PLANK_EDGE_ALONG_X, False),
                     ("plank", GREEN, (0, -plank_beside, 0.025), PLANK_EDGE_ALONG_X, False),
                     ("cube", YELLOW, (cube_beside, 0, 0.025), FLAT, False),
                     ("pillar", GREY, (-cube_beside, 0, 0.05), FLAT, False)]),
    ("train_p03_pinwheel", "target cube in a pinwheel: a pillar along y at +x and one along x at +y, each shifted "
     "past the corner, a cube at -x and a plank on edge at -y",
     2.0, [("cube", RED, (0, 0, 0.025), FLAT, True),
           ("pillar", BLUE, (cube_beside, 0.025, 0.025), PILLAR_ALONG_Y, False),
           ("pillar", GREEN, (-0.025, cube_beside, 0.025), PILLAR_ALONG_X, False),
           ("cube", YELLOW, (-cube_beside, 0, 0.025), FLAT, False),
           ("plank", GREY, (0, -plank_beside, 0.025), PLANK_EDGE_ALONG_X, False)]),
    ("train_p04_cylinder_target", "the cylinder is the target: cubes at +-x, pillars lying along x at +-y",
     -2.4, [("cylinder", RED, (0, 0, 0.025), FLAT, True),
            ("cube", BLUE, (CYL_R + GAP + HALF_CUBE, 0, 0.025), FLAT, False),
            ("cube", GREEN, (-(CYL_R + GAP + HALF_CUBE), 0, 0.025), FLAT, False),
            ("pillar", YELLOW, (0, cube_beside, 0.025), PILLAR_ALONG_X, False),
            ("pillar", GREY, (0, -cube_beside, 0.025), PILLAR_ALONG_X, False)]),
    ("train_p05_tall_posts", "target cube between two standing pillars at +-x and two planks on edge along x at +-y",
     1.3, [("cube", RED, (0, 0, 0.025), FLAT, True),
           ("pillar", BLUE, (cube_beside, 0, 0.05), FLAT, False),
           ("pillar", GREEN, (-cube_beside, 0, 0.05), FLAT, False),
           ("plank", YELLOW, (0, plank_beside, 0.025), PLANK_EDGE_ALONG_X, False),
           ("plank", GREY, (0, -plank_beside, 0.025), PLANK_EDGE_ALONG_X, False)]),
    ("train_p06_pillars_along_y", "target cube between two pillars lying along y at +-x, a cube at +y, the cylinder "
     "at -y and a plank on edge along y beyond the +x pillar",
     -0.3, [("cube", RED, (0, 0, 0.025), FLAT, True),
            ("pillar", BLUE, (cube_beside, 0, 0.025), PILLAR_ALONG_Y, False),
            ("pillar", GREEN, (-cube_beside, 0, 0.025), PILLAR_ALONG_Y, False),
            ("cube", YELLOW, (0, cube_beside, 0.025), FLAT, False),
            ("cylinder", GREY, (0, -cyl_beside, 0.025), FLAT, False),
            ("plank", BROWN, (cube_beside + HALF_CUBE + GAP + HALF_PLANK_T, 0, 0.025), PLANK_EDGE_ALONG_Y, False)]),
]


if __name__ == "__main__":
  os.makedirs(OUT, exist_ok=True)
  for name, description, angle, objs in SCENES:
    scenario = S.laid_out(name, [S.ScenarioObject(*o) for o in objs], angle)
    S.save_scenario(os.path.join(OUT, f"{name}.json"), scenario)
    print(name, "ok:", description)
