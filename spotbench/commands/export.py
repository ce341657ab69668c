"""The export's implementation moved to spotbench.train.export, where a study can import it; this
module keeps the old import path (`from spotbench.commands.export import export_run`) working.
The `spotbench export` command itself is registered in commands/robot_cmd.py."""

from __future__ import annotations

from spotbench.train.export import (
    action_semantics,
    actor_modules,
    export_model,
    export_run,
    observation_layout,
)

__all__ = ["action_semantics", "actor_modules", "export_model", "export_run", "observation_layout"]
