"""The episode layer: one job → its attempts → their records, the same on every cell (:mod:`.layer`);
the simulated cell (:mod:`.sim_cell`) and the robot cell (:mod:`.robot_cell`) are what differs."""

from dmpctl.episodes.layer import (
    Cell,
    Episode,
    EpisodeRecord,
    Job,
    Strategies,
    Verdict,
    run_episodes,
    summary_row,
)

__all__ = ["Cell", "Episode", "EpisodeRecord", "Job", "Strategies", "Verdict", "run_episodes", "summary_row"]
