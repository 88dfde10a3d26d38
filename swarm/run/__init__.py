"""Running the swarm: in one process (`inprocess`), as processes (`launcher`), as batches of
trials (`experiments`), and the tables made from them (`results`)."""
