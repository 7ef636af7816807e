"""Judging missions: the pre-flight check (before flying) and the analysis of a flown run."""
