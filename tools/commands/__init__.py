"""The `sonarnav` commands, a module each: `NAMES` (the command names it answers), `add(sub)` (its
arguments) and `run(args)` (its run, returning the exit status)."""

from . import (bench, deploy, evaluate, export, instruments, recording, router, scenario, segment, service, sim,
               study, viewer)

COMMANDS = (sim, service, router, scenario, study, deploy, recording, segment, evaluate, export, instruments, viewer,
            bench)
