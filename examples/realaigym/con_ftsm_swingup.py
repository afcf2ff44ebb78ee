"""A RealAIGym leaderboard entry (DFKI's format) running our swing-up tracker: copy it into DFKI's
``leaderboard/{pendubot,acrobot}/robustness_v2/`` folder and score it with their benchmarker,

    python benchmark_controller.py con_ftsm_swingup.py

or with ours, compiled, from anywhere: ``python -m ftsm_fast realaigym pendubot --entry ftsm
--out out/mine``.

``controller`` is :class:`ftsm_fast.realaigym.dfki_adapter.TrackerController` on the entry
shipped for the robot (``--entry ftsm``): the coupled NFTSM tracker ``track_nftsm`` with the TSM
observer on our IPOPT swing-up and its TVLQR surface rows, tuned on the protocol. Needs
ftsm-fast and DFKI's ``double_pendulum`` package.
"""

from sim_parameters import robot

from ftsm_fast.realaigym.dfki_adapter import TrackerController

name = "ftsm_swingup"
leaderboard_config = {
    "csv_path": name + "/sim_swingup.csv",
    "name": name,
    "simple_name": "NFTSM swing-up",
    "short_description": "A coupled non-singular fast terminal sliding surface along TVLQR"
                         " rows, with a TSM disturbance observer.",
    "readme_path": f"readmes/{name}.md",
    "username": "ftsm-fast",
}

controller = TrackerController(robot, "ftsm")
controller.init()
