"""Audio conditioning: music features (``features``), synthetic paired music (``synth``),
paired-dataset loaders (``datasets``) and the audio adapter aligned to motion latents
(``adapter``). Import the submodules directly (librosa loads only with ``features``)."""
