//! Sweep files, the sweep run, results.csv, summary.json, shards, resume and merge.
