"""Scenario campaigns: schema, closed-loop runner, NNS metrics, results store, reports."""
