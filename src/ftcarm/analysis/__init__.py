"""What a run or a sweep is judged by: metrics, comparison, diagnosis, sweeps, tuning."""
