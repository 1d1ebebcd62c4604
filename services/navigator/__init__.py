"""The navigator: Kobayashi & Sugihara's self-consistent method, its two baselines, stick
steering, and its Zenoh service."""
