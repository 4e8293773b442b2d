"""The bundled studies (YAML files), installed as the package data of ``optsample.studies``."""
