"""What the runs mean: reading completed runs, grouping seeds, statistics over them, the Q map,
the value ladder and the figures. Reads run files through `run.files`; never trains."""
