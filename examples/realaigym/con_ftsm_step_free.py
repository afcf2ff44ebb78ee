"""A RealAIGym leaderboard entry (DFKI's format) running our generated law: copy it into DFKI's
``leaderboard/{pendubot,acrobot}/robustness_v2/`` folder and score it with their benchmarker,

    python benchmark_controller.py con_ftsm_step_free.py

or with ours from anywhere (same protocol, about 2 s a case instead of our compiled loop's
milliseconds, since every step calls the controller from Python):

    python -m ftsm_fast realaigym pendubot --controller con_ftsm_step_free.py --out out/mine

``controller`` is :class:`ftsm_fast.realaigym.dfki_adapter.GeneratedController`: the paper's
case-B law (law 58, ``step_free``) of the robot's generated model, tracking DFKI's iLQR swing-up
with the registry's default gains. Needs ftsm-fast and DFKI's ``double_pendulum`` package.
"""

import os

from sim_parameters import design, robot

from ftsm_fast.realaigym.dfki_adapter import GeneratedController

name = "ftsm_step_free"
leaderboard_config = {
    "csv_path": name + "/sim_swingup.csv",
    "name": name,
    "simple_name": "NFTSM law 58",
    "short_description": "The paper's case-B sliding-mode law tracking an iLQR swing-up.",
    "readme_path": f"readmes/{name}.md",
    "username": "ftsm-fast",
}

csv_path = os.path.join("../../../data/trajectories", design, "model_1.1", robot,
                        "ilqr_1/trajectory.csv")
controller = GeneratedController(robot, "step_free", os.path.abspath(csv_path))
controller.init()
