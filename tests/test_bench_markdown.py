"""Tests of ``optsample bench --markdown`` (optsample.bench.markdown_report, the CLI flag)."""

from __future__ import annotations

import datetime

from optsample.bench import markdown_report
from optsample.cli import build_parser


def test_markdown_report_has_date_machine_command_and_every_value():
    """Oracle: specification (docs/benchmarks.md is generated with the date and the machine): the
    fixed date, each machine entry, the command and every section's key and value appear, a pipe in
    a value is escaped so the table keeps its two columns."""
    when = datetime.datetime(2026, 1, 2, 3, 4, tzinfo=datetime.timezone.utc)
    text = markdown_report({"estimation": {"speedup": 12.5, "note": "a|b"}, "codegen": {"n": 3}},
                           ["optsample", "bench", "--quick"], when=when,
                           machine={"cores available": "2", "python": "3.11"})
    assert "- date: 2026-01-02 03:04 UTC" in text
    assert "- cores available: 2" in text and "- python: 3.11" in text
    assert "`optsample bench --quick`" in text
    assert "## estimation" in text and "## codegen" in text
    assert "| speedup | 12.5 |" in text
    assert "| note | a\\|b |" in text
    assert "| n | 3 |" in text


def test_cli_markdown_flag_defaults_to_docs_benchmarks():
    """Oracle: specification: ``--markdown`` alone writes docs/benchmarks.md, a path overrides it,
    and without the flag nothing is written."""
    parser = build_parser()
    assert parser.parse_args(["bench", "--markdown"]).markdown == "docs/benchmarks.md"
    assert parser.parse_args(["bench", "--markdown", "x.md"]).markdown == "x.md"
    assert parser.parse_args(["bench"]).markdown is None
