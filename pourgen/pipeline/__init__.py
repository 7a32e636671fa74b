"""Whole-dataset generation: a deterministic plan of jobs, executors that run them
(local worker processes, or Ray tasks on a cluster), resume, retries and the index."""
