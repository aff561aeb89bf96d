from __future__ import annotations

import argparse
import hashlib

import pytest
import torch
import torch.nn.functional as F  # noqa: N812

from riskaware_nav.perception.model import segnet
from riskaware_nav.training.encoder_weights import EncoderWeightsError, load_encoder_weights
from torchvision_vgg import VGG16_CFG, VGG19_CFG, vgg_state

pytestmark = pytest.mark.usefixtures('one_torch_thread', 'torch_seed')


def _vgg_features(state: dict[str, torch.Tensor], x: torch.Tensor, batch_norm: bool):
    """torchvision's VGG16 ``features`` in eval mode, written with torch.nn.functional."""
    index = 0
    for v in VGG16_CFG:
        if v == 'M':
            x = F.max_pool2d(x, 2, 2)
            index += 1
            continue
        x = F.conv2d(
            x, state[f'features.{index}.weight'], state[f'features.{index}.bias'], padding=1
        )
        if batch_norm:
            bn = f'features.{index + 1}.'
            x = F.batch_norm(
                x,
                state[bn + 'running_mean'],
                state[bn + 'running_var'],
                state[bn + 'weight'],
                state[bn + 'bias'],
            )
        x = F.relu(x)
        index += 3 if batch_norm else 2
    return x


def _encoder(model, x: torch.Tensor) -> torch.Tensor:
    for block in model.encoder:
        x = F.max_pool2d(block(x), 2, 2)
    return x


@pytest.mark.parametrize('batch_norm', [False, True], ids=['vgg16', 'vgg16_bn'])
def test_a_torchvision_vgg16_file_starts_the_encoder_as_vgg16_features(tmp_path, batch_norm):
    state = vgg_state(VGG16_CFG, batch_norm)
    path = tmp_path / 'vgg16_features.pth'
    torch.save(state, path)
    model = segnet(width=1.0)
    decoder_before = {k: v.clone() for k, v in model.decoder.state_dict().items()}
    record = load_encoder_weights(model, path)
    assert record.file == 'vgg16_features.pth'
    assert record.variant == ('vgg16_bn' if batch_norm else 'vgg16')
    assert len(record.sha256) == 64
    assert record.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    x = torch.randn(2, 3, 32, 64)
    model.eval()
    with torch.no_grad():
        ours, theirs = _encoder(model, x), _vgg_features(state, x, batch_norm)
    assert ours.shape == theirs.shape == (2, 512, 1, 2)
    torch.testing.assert_close(ours, theirs, rtol=1e-3, atol=1e-3)  # 13 layers of rounding
    encoder = model.encoder[0][0]
    assert torch.equal(encoder[0].weight, state['features.0.weight'])
    if batch_norm:
        assert int(encoder[1].num_batches_tracked) == 12345
    for key, value in model.decoder.state_dict().items():
        assert torch.equal(value, decoder_before[key])  # the decoder is left as initialised


def test_the_width_must_be_one(tmp_path):
    path = tmp_path / 'vgg16.pth'
    torch.save({'features.0.weight': torch.zeros(64, 3, 3, 3)}, path)
    with pytest.raises(EncoderWeightsError, match=r'need --width 1 .*got width 0\.5$'):
        load_encoder_weights(segnet(width=0.5), path)


def test_another_architecture_is_refused_naming_the_first_mismatching_key(tmp_path):
    model = segnet(width=1.0)
    path = tmp_path / 'vgg19.pth'
    torch.save(vgg_state(VGG19_CFG, batch_norm=False), path)
    # vgg19's fourth 256-channel conv is features.16; vgg16's next conv is features.17.
    with pytest.raises(
        EncoderWeightsError,
        match=r'vgg16 state dict: no features\.17\.weight \(expected \(512, 256',
    ):
        load_encoder_weights(model, path)
    state = vgg_state(VGG16_CFG, batch_norm=True)
    state['features.4.weight'] = torch.zeros(32)
    torch.save(state, path)
    with pytest.raises(
        EncoderWeightsError, match=r'features\.4\.weight has shape \(32,\), expected \(64,\)$'
    ):
        load_encoder_weights(model, path)
    torch.save({'conv1.weight': torch.zeros(64, 3, 7, 7)}, path)  # a resnet
    with pytest.raises(EncoderWeightsError, match=r'no features\.0\.weight'):
        load_encoder_weights(model, path)


def test_a_file_that_is_not_weights_only_is_refused_in_one_line(tmp_path):
    path = tmp_path / 'pickled.pth'
    torch.save({'features.0.weight': torch.zeros(64, 3, 3, 3), 'args': argparse.Namespace()}, path)
    with pytest.raises(EncoderWeightsError, match='not a weights-only torch file') as error:
        load_encoder_weights(segnet(width=1.0), path)
    assert '\n' not in str(error.value)
    path.write_bytes(b'not a torch file')
    with pytest.raises(EncoderWeightsError, match=r'encoder weights .*pickled\.pth: '):
        load_encoder_weights(segnet(width=1.0), path)


@pytest.mark.parametrize(
    'content',
    [b'hello world\nthis is text\n', b'', b'x', b'PK\x03\x04truncated', b'\x80\x02'],
    ids=['text', 'empty', 'one-byte', 'truncated-zip', 'truncated-pickle'],
)
def test_a_file_that_is_not_a_torch_file_is_refused_in_one_line(tmp_path, content):
    path = tmp_path / 'notes.txt'
    path.write_bytes(content)
    with pytest.raises(EncoderWeightsError, match=r'encoder weights .*notes\.txt: ') as error:
        load_encoder_weights(segnet(width=1.0), path)
    assert '\n' not in str(error.value)
