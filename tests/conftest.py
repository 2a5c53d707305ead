"""The suite's report hooks: the fuzzing tests' figures (tests/fuzz_campaign.py), said at the end
of a run that ran any of them."""

from __future__ import annotations

import sys

import pytest


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    campaign = sys.modules.get("tests.fuzz_campaign")
    if campaign is None:
        return
    ran = [t for t in campaign.TALLIES.values() if t.ran]
    if not ran:
        return
    write = terminalreporter.write_line
    write(f"fuzzing, profile {campaign.PROFILE}"
          + (f", FUZZ_SEED={campaign.FUZZ_SEED}, FUZZ_SECONDS={campaign.FUZZ_SECONDS:g}"
             if campaign.PROFILE == "fuzz" else ""))
    for tally in ran:
        write(tally.line())
    messages = sum(t.messages for t in ran)
    seconds = sum(t.seconds for t in ran)
    write(f"fuzz total: {messages:,} generated messages in {seconds:.1f} s, "
          f"{messages / seconds if seconds else 0.0:,.0f} messages/s")
