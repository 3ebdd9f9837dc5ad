"""The best-known tasks finished of the LoRR 2024 main round (the Benchmark-Archive's README, as
../shared/benchmarks/lorr-2024/SOURCES.md quotes it), by problem name."""

BEST_KNOWN = {
    "RANDOM-01": 696, "RANDOM-02": 1260, "RANDOM-03": 2368, "RANDOM-04": 2585, "RANDOM-05": 3050,
    "CITY-01": 8445, "CITY-02": 17010, "GAME": 23274, "SORTATION": 152714, "WAREHOUSE": 154834,
}
