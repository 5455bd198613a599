"""Layer 3, data (paper §3.3, supp. D): expert episodes, the collected dataset, training samples.

- `episodes`: sampling start and goal per goal type and the A* expert path;
- `collect`: the dataset on disk (per-scene maps, `episodes.jsonl`, RGB-D per
  episode), parallel, sharded and resumable;
- `dataset`: `FloVerseDataset`, the torch dataset of supp. D training samples.
"""
