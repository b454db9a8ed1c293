"""One run and many: the composed config, the two-phase experiment loop, the files a run writes
(and reads back), the Hydra app with its guards, and how a cluster job's failure is told."""
