"""Layer 3, data (paper §3.3, supp. D): expert episodes, the collected dataset, training samples.

- `episodes`: sampling start and goal per goal type and the A* expert path (`LevelMaps`: a level's maps);
- `collect`: the dataset on disk (per-scene maps, `episodes.jsonl`, RGB-D per
  episode), parallel, sharded and resumable;
- `recovery`: recovery samples, the expert's answer from poses off its path (DAgger-like data);
- `dataset`: `FloVerseDataset`, the torch dataset of supp. D training samples;
- `rooms`: a dataset's typed rooms (`rooms_<L>.json`) and the room prior of its training apartments.
"""
