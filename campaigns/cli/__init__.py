"""The `bridgead` console script: the top of the stack, the one place that imports every package.

`campaigns.cli.main` dispatches to one module per subcommand here; each defines
`configure(parser)` and `main(args) -> int` and is imported only when invoked, so
`bridgead --help` and light commands do not pay for torch or MuJoCo. The modules are thin
glue: the work itself lives in `worlds`, `controllers`, `campaigns` and `bridgead`.
"""
