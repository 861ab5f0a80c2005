"""``beesight config show`` with the SITL's tables: what it prints loads back the same."""


def test_config_show_prints_the_effective_configuration_that_loads_back_the_same(tmp_path):
    """``beesight config show``: defaults with the user's keys over them, as TOML that loads
    back to exactly the configuration a flight would use (the harness's tables too)."""
    from beesight.companion.config import effective_toml, load_config
    from beesight.sitl.config import load_sim_config

    user = tmp_path / "mine.toml"
    user.write_text('[control]\nmodel = "turn_at_threshold"\n[sitl]\nworld = "pillars"\n')
    text = effective_toml(user)
    assert 'model = "turn_at_threshold"' in text and 'world = "pillars"' in text
    shown = tmp_path / "shown.toml"
    shown.write_text(text)
    assert load_config(shown) == load_config(user)
    assert load_sim_config(shown) == load_sim_config(user)
    assert load_config(shown) != load_config()  # the user's key is in it
