"""Robot drivers (tsotan_dist/drivers.py): the perfect one goes where it is told; the delayed one stays
put while its schedule delays it, and the same seed delays it the same way in every process."""

from tsotan_dist.config import ExecutionConfig
from tsotan_dist.drivers import DelayedDriver, PerfectDriver, make_driver

DELAYED = ExecutionConfig(driver="delayed", delay_probability=0.3, delay_ticks=(1, 3), seed=7)


def test_the_perfect_driver_is_where_it_was_told():
    driver = make_driver(ExecutionConfig(), 1, 0, (0, 0))
    assert isinstance(driver, PerfectDriver) and driver.stalled(1) == 0
    driver.start_move(1, (1, 0))
    assert driver.cell() == (1, 0) and driver.finished()


def test_the_delayed_driver_stays_put_while_stalled_and_moves_otherwise():
    driver = make_driver(DELAYED, 2, 1, (0, 0))
    assert isinstance(driver, DelayedDriver)
    cell, stalls = (0, 0), 0
    for t in range(1, 60):
        stalled = driver.stalled(t)
        target = (cell[0] + 1, 0)
        driver.start_move(t, target)
        if stalled:
            stalls += 1
            assert driver.cell() == cell and not driver.finished()
        else:
            assert driver.cell() == target and driver.finished()
        cell = driver.cell()
    assert stalls == driver.delayed_ticks > 0


def test_two_processes_build_drivers_that_see_the_same_delays():
    def stalls(index, start):
        driver = make_driver(DELAYED, 3, index, start)
        return [driver.stalled(t) for t in range(1, 100)]

    assert stalls(2, (0, 0)) == stalls(2, (5, 5)) != stalls(0, (0, 0))
