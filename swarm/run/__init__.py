"""Running the swarm: in one process (`inprocess`), as processes (`launcher`), as batches of
trials (`experiments`, `batch`; a realtime trial by `realtime_trial`), and the tables made from
them (`results`)."""
