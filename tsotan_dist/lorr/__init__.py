"""The League of Robot Runners (LoRR 2024) adapter: its instances, its rules, its output format.

One concept per module: `problem` reads an instance, `rules` plays LoRR's timestep order, `planner` is a
heading-aware PIBT, `schedulers` decide each robot's task, `output` writes the Start-Kit's output file,
`check` replays such a file independently, `run` wires them into one run with a step budget.
The rules follow the Start-Kit (MAPF-Competition/Start-Kit, tag v2.1.2); see docs/lorr.md.
"""
