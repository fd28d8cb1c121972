"""Scoring depth maps: devkit metrics (:mod:`.metrics`), pairing and scoring files on disk
(:mod:`.scoring`), the report files (:mod:`.reports`) and CI gates on the figures (:mod:`.gates`)."""
