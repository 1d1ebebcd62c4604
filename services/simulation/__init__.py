"""What a simulated walk achieved: the summary of `railstep simulate`."""
