"""One module per `bridgead` subcommand: each defines `configure(parser)` and `main(args) -> int`.

They are thin glue between the packages (`bridgead.cli` is the top of the stack and may
import everything); the work itself lives in `worlds`, `controllers`, `campaigns` and
`bridgead`.
"""
