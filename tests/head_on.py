"""The head-on frontal scenario of the runner and reference tests: a car driving at 8 m/s
in the ego's lane towards the ego (10 m/s), 70 m ahead at t = 0."""


def head_on_scenario(jitter_s_m: float | None = None) -> str:
    """The scenario as a campaign file's `scenarios:` entry (YAML text)."""
    jitter = "" if jitter_s_m is None else f", jitter: {{s_m: {jitter_s_m}}}"
    actor = f"{{kind: car, target: true, waypoints: [[0, 70, 0], [10, -10, 0]]{jitter}}}"
    return ("  - id: head-on\n    type: frontal\n    world: straight\n    ego: {speed_mps: 10}\n"
            f"    actors:\n      - {actor}\n")
