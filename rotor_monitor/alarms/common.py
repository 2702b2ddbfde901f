"""What every alarm monitor shares: the operator's number format."""


def fmt(value: float, digits: int = 1) -> str:
    """Return a number for an operator screen (fixed decimals, 'nan' kept)."""
    return f'{value:.{digits}f}'
