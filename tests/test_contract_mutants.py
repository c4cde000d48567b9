"""Tests written to kill surviving mutants of the mutation run (tools/mutation/run.sh).

Each test names the contract it pins; docs/mutation/triage.md maps survivors to them.
"""
