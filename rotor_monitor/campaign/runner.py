"""
Campaign replay: many bags replayed into the run catalog, in parallel.

Each bag (or CAN log) is one task, run in one of N local worker
processes (default) or on a Dask distributed cluster (``scheduler``
``tcp://host:8786``, :class:`distributed.Client`). A task replays its bag
(:func:`rotor_monitor.offline.replay.replay`, order tracking in the worker's own
process), writes its report folder ``OUT/<bag>-<hash>/`` (built in
``<folder>.partial`` and renamed when complete) and its run in the catalog
(:meth:`rotor_monitor.campaign.catalog.Catalog.write_run`, one transaction). A bag
that fails is recorded as failed with its error and the others go on; a
bag already in the catalog with the same config is skipped unless
``force``. Progress (bags done / failed / skipped, hours of data, real
time factor, bags per minute) goes to stderr. The command line is
:mod:`rotor_monitor.commands.campaign`.
"""
from concurrent.futures import as_completed, ProcessPoolExecutor
from dataclasses import dataclass
import multiprocessing
import os
from pathlib import Path
import shutil
import sys
import time
from typing import Callable, Iterable, Optional, TextIO

from rotor_model.errors import RotorModelError

OK, FAILED, SKIPPED = 'ok', 'failed', 'skipped'


@dataclass(frozen=True)
class CampaignTask:
    """
    One bag of a campaign: what a worker needs to replay it and record the run.

    ``catalog`` a ``--catalog`` value (path or URL); ``out_dir`` parent of
    the report folders; ``params_file`` comparator_node parameters YAML
    ('' = node defaults); ``rerun`` write ``replay.rrd``; ``force`` replay
    even when the run is in the catalog.
    """

    bag: str
    config: str
    catalog: str
    out_dir: str
    params_file: str = ''
    rerun: bool = True
    force: bool = False


@dataclass(frozen=True)
class TaskOutcome:
    """
    What became of one task: ``status`` ok / failed / skipped.

    ``data_s`` seconds of data replayed (0 when failed or skipped),
    ``wall_s`` the task's time, ``run_id`` its catalog row (None when the
    failure could not even be recorded), ``error`` why it failed.
    """

    bag: str
    status: str
    data_s: float = 0.0
    wall_s: float = 0.0
    run_id: Optional[int] = None
    report_dir: str = ''
    error: str = ''


def report_dir_for(task: CampaignTask, bag_sha256: str) -> Path:
    """Return the report folder of a bag: ``OUT/<bag name>-<first 8 hex of its hash>``."""
    name = Path(task.bag.rstrip('/')).name or 'bag'
    return Path(task.out_dir) / f'{name}-{bag_sha256[:8]}'


def _error_text(err: BaseException) -> str:
    """Return one line describing an exception (type and message)."""
    text = ' '.join(str(err).split()) or type(err).__name__
    return text if isinstance(err, RotorModelError) else f'{type(err).__name__}: {text}'


def replay_bag(task: CampaignTask) -> TaskOutcome:
    """
    Replay one bag, write its report folder and its run in the catalog (a worker's task).

    Never raises for a bad bag: the failure is written to the catalog as a
    failed run and returned.
    """
    from rotor_monitor.campaign.catalog import open_catalog, run_key
    start = time.perf_counter()
    key = run_key(task.bag, task.config, task.params_file)
    with open_catalog(task.catalog) as catalog:
        if not task.force:
            known = catalog.find_run(key)
            if known is not None:
                return TaskOutcome(task.bag, SKIPPED, 0.0, time.perf_counter() - start,
                                   known['id'], known['report_dir'], known['error'])
        folder = report_dir_for(task, key.bag_sha256)
        try:
            doc = _replay_into(task, folder)
        except Exception as err:  # noqa: B902 - any bag failure is recorded, the campaign goes on
            error = _error_text(err)
            run_id = catalog.write_run(key, None, error=error)
            return TaskOutcome(task.bag, FAILED, 0.0, time.perf_counter() - start, run_id,
                               '', error)
        run_id = catalog.write_run(key, doc, report_dir=str(folder))
    return TaskOutcome(task.bag, OK, float(doc['replay']['data_s']),
                       time.perf_counter() - start, run_id, str(folder))


def _replay_into(task: CampaignTask, folder: Path) -> dict:
    """Replay ``task.bag`` into ``folder`` (built as ``folder.partial``); return the summary."""
    from rotor_monitor.commands.replay import comparator_from_params
    from rotor_monitor.offline.replay import replay, ReplaySettings
    from rotor_monitor.offline.report import jsonable, write_report
    partial = folder.with_name(folder.name + '.partial')
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    # One process per task: the workers already use the cores (and Dask's are daemons).
    settings = ReplaySettings(
        comparator=comparator_from_params(task.params_file), progress=False, parallel=False,
        rerun_path=str(partial / 'replay.rrd') if task.rerun else '')
    doc = jsonable(write_report(replay(task.bag, task.config, settings), partial))
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(partial, folder)
    return doc


class Progress:
    """Campaign progress on a stream: bags done / failed / skipped, hours of data, rate."""

    def __init__(self, total: int, stream: Optional[TextIO] = None):
        """Count towards ``total`` bags, writing lines to ``stream`` (default stderr)."""
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.outcomes = []

    def add(self, outcome: TaskOutcome) -> None:
        """Count one finished task and print the campaign's state."""
        self.outcomes.append(outcome)
        counts = {s: sum(o.status == s for o in self.outcomes) for s in (OK, FAILED, SKIPPED)}
        data_s = sum(o.data_s for o in self.outcomes)
        wall = max(time.perf_counter() - self.start, 1e-9)
        detail = outcome.error if outcome.status == FAILED else outcome.report_dir
        print(f'campaign: {len(self.outcomes)}/{self.total} bags ({counts[OK]} ok, '
              f'{counts[FAILED]} failed, {counts[SKIPPED]} skipped), {data_s / 3600.0:.3f} h '
              f'of data in {wall:.0f} s = {data_s / wall:.1f}x real time, '
              f'{60.0 * len(self.outcomes) / wall:.1f} bags/min | {outcome.bag}: '
              f'{outcome.status}{" " + detail if detail else ""}', file=self.stream, flush=True)


def _record_crash(task: CampaignTask, err: BaseException) -> TaskOutcome:
    """Record a task whose worker died (killed, out of memory) as a failed run."""
    from rotor_monitor.campaign.catalog import open_catalog, run_key
    error = f'worker died: {_error_text(err)}'
    with open_catalog(task.catalog) as catalog:
        run_id = catalog.write_run(run_key(task.bag, task.config, task.params_file), None,
                                   error=error)
    return TaskOutcome(task.bag, FAILED, run_id=run_id, error=error)


def run_local(tasks: list, workers: int, on_done: Callable[[TaskOutcome], None]) -> list:
    """Run ``tasks`` in ``workers`` local processes; call ``on_done`` per outcome; return them."""
    outcomes = []
    # spawn: a worker starts clean (no inherited threads or database connections).
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context('spawn')) as pool:
        futures = {pool.submit(replay_bag, task): task for task in tasks}
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except Exception as err:  # noqa: B902 - a dead worker fails its bag only
                outcome = _record_crash(futures[future], err)
            outcomes.append(outcome)
            on_done(outcome)
    return outcomes


def run_dask(tasks: list, scheduler: str, on_done: Callable[[TaskOutcome], None]) -> list:
    """Run ``tasks`` on the Dask cluster at ``scheduler``; call ``on_done`` per outcome."""
    from distributed import as_completed as dask_completed
    from distributed import Client
    outcomes = []
    try:
        client = Client(scheduler, timeout='20s')
    except (OSError, TimeoutError) as err:
        raise RotorModelError(f'--scheduler {scheduler}: cannot connect ({err})') from None
    with client:
        futures = client.map(replay_bag, tasks, pure=False,
                             key=[f'replay-{i}-{Path(t.bag).name}' for i, t in enumerate(tasks)])
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        for future in dask_completed(futures):
            try:
                outcome = future.result()
            except Exception as err:  # noqa: B902 - a dead worker fails its bag only
                outcome = _record_crash(by_key[future.key], err)
            outcomes.append(outcome)
            on_done(outcome)
    return outcomes


def campaign_replay(bags: Iterable[str], config: str, catalog: str = '', out_dir: str = '',
                    workers: int = 1, scheduler: str = '', params_file: str = '',
                    rerun: bool = True, force: bool = False,
                    stream: Optional[TextIO] = None) -> list:
    """
    Replay ``bags`` into the catalog (see the module docstring); return the TaskOutcomes.

    Progress lines go to ``stream`` (default stderr).

    Raises RotorModelError before any replay for a missing bag or config.
    """
    from rotor_monitor.campaign.catalog import catalog_url, default_catalog_path, open_catalog
    bags = list(bags)
    if not bags:
        raise RotorModelError('campaign replay: give at least one bag or log')
    for bag in bags:
        if not os.path.exists(bag):
            raise RotorModelError(f'bag {bag}: no such file or directory')
    if not Path(config).is_file():
        raise RotorModelError(f'--config {config}: no such file')
    if params_file and not Path(params_file).is_file():
        raise RotorModelError(f'--params-file {params_file}: no such file')
    if workers < 1:
        raise RotorModelError(f'--workers {workers}: must be >= 1')
    stream = sys.stderr if stream is None else stream
    url = catalog_url(catalog)
    out_dir = os.path.abspath(out_dir or default_catalog_path().parent / 'reports')
    with open_catalog(url) as opened:  # create/upgrade once, before the workers race to it
        print(f'campaign: {len(bags)} bags -> catalog {opened.url}, reports in {out_dir}',
              file=stream, flush=True)
    tasks = [CampaignTask(os.path.abspath(b), os.path.abspath(config), url, out_dir,
                          os.path.abspath(params_file) if params_file else '', rerun, force)
             for b in bags]
    progress = Progress(len(tasks), stream)
    if scheduler:
        return run_dask(tasks, scheduler, progress.add)
    return run_local(tasks, min(workers, len(tasks)), progress.add)
