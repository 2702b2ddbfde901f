"""What every alarm monitor shares: the time base and the operator's number format."""

NS = 1_000_000_000  # message stamps are integer ns


def fmt(value: float, digits: int = 1) -> str:
    """Return a number for an operator screen (fixed decimals, 'nan' kept)."""
    return f'{value:.{digits}f}'
