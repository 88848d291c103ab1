"""Evaluation (SPEC §8): the parallel episode runner, the protocol, and its results.

    run_episodes(make_env, layouts, n_episodes, policy_factory, seed=, n_envs=, threads=, processes=)
                                                      hidecli.evaluation.runner   (-> [EpisodeRecord])
    resolve_agent(ref, seeds) / evaluate(agents, layouts, episodes=500) / write_videos(...)
                                                      hidecli.evaluation.protocol
    HierarchicalPolicy, ScriptedBallPolicy, RandomPolicy, untrained_policy
                                                      hidecli.evaluation.policies
    to_json_dict / write_json / write_csv / table     hidecli.evaluation.results

Nothing here imports torch or MuJoCo until an evaluation runs.
"""

from hidecli.evaluation.runner import BatchPolicy, EpisodeRecord, EpisodeSpec, episode_seed, episode_specs, run_episodes

__all__ = ["BatchPolicy", "EpisodeRecord", "EpisodeSpec", "episode_seed", "episode_specs", "run_episodes"]
