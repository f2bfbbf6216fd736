"""A Ray worker set-up hook for the tests: the Ray worker recording shard 0 dies (os._exit, as
a killed process or a lost node would) right after its first finished episode, once per
marker file. Every `write_episode` is logged beside the marker, so a test sees what each run
of a task recorded. Used as runtime_env={"worker_process_setup_hook": "support.ray_faults.install"}."""

from __future__ import annotations

import os

MARKER_ENV = "CGTL_TEST_RAY_KILL_MARKER"


def install() -> None:
    marker = os.environ.get(MARKER_ENV)
    if not marker:
        return
    from cgtl_lr.recorders.writer import DatasetWriter

    original = DatasetWriter.write_episode

    def write_episode(self, index, frames):
        original(self, index, frames)
        with open(marker + ".log", "a") as log:
            log.write(f"{self.root.name} {index} {os.getpid()}\n")
        if self.root.name != "shard-00":
            return
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:  # killed once already: this is the retry
            return
        os._exit(1)

    DatasetWriter.write_episode = write_episode
