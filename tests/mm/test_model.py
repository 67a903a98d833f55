"""The reference network: lift geometry, BEV pooling, shapes, loss falls on a fixed batch."""
import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')
import torch  # noqa: E402


def _vt(**kw):
    from shelfocc.mm.models import ShelfOccLSSViewTransform
    args = dict(in_channels=8, out_channels=4, depth_bins=(1.0, 41.0, 2.0), downsample=8,
                bev_size=(100, 100))
    args.update(kw)
    return ShelfOccLSSViewTransform(**args)


def test_frustum_points_reproject_to_pixel_centres(plugin, cam2ego_matrix):
    vt = _vt()
    k = torch.tensor([[50.0, 0, 33.0], [0, 52.0, 17.0], [0, 0, 1]], dtype=torch.float64)
    c2g = torch.as_tensor(cam2ego_matrix(0.7, 1.5))
    pts = vt.frustum_points(k[None, None], c2g[None, None], 4, 6)[0, 0].numpy()   # (D, 4, 6, 3)
    g2c = np.linalg.inv(c2g.numpy())
    cam = pts @ g2c[:3, :3].T + g2c[:3, 3]
    uv = cam @ k.numpy().T
    uv = uv[..., :2] / uv[..., 2:]
    vv, uu = np.meshgrid((np.arange(4) + 0.5) * 8, (np.arange(6) + 0.5) * 8, indexing='ij')
    assert np.allclose(uv[..., 0], uu[None]) and np.allclose(uv[..., 1], vv[None])
    # z-depth of bin k is its centre d0 + (k + 0.5) * step
    assert np.allclose(cam[:, 0, 0, 2], 1.0 + (np.arange(20) + 0.5) * 2.0)


def test_splat_matches_histogram(plugin):
    vt = _vt(bev_size=(20, 10), pc_range=(-10, -5, -1, 10, 5, 3))
    rng = np.random.default_rng(0)
    pts = rng.uniform([-12, -6, -2], [12, 6, 4], size=(1, 1, 3, 5, 7, 3))
    feats = torch.ones(1, 1, 3, 5, 7, 2, dtype=torch.float64)
    bev = vt.splat(feats, torch.as_tensor(pts)).numpy()                    # (1, 2, 20, 10)
    p = pts.reshape(-1, 3)
    keep = (p[:, 2] >= -1) & (p[:, 2] < 3)
    hist, _, _ = np.histogram2d(p[keep, 0], p[keep, 1], bins=(20, 10), range=((-10, 10), (-5, 5)))
    assert np.allclose(bev[0, 0], hist) and np.allclose(bev[0, 1], hist)


def test_head_shape_and_layout(plugin):
    from shelfocc.mm.models import ShelfOccChannelToHeightHead
    head = ShelfOccChannelToHeightHead(8, grid_shape=(20, 20, 4), num_classes=3)
    out = head(torch.randn(2, 8, 10, 10))
    assert out.shape == (2, 20, 20, 4, 3)
    # channel c of the last layer is height c // K, class c % K
    head = ShelfOccChannelToHeightHead(8, grid_shape=(10, 10, 4), num_classes=3)
    last = head.predicter[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.arange(12, dtype=torch.float32))
    out = head(torch.randn(1, 8, 10, 10))
    assert out[0, 3, 5, 2, 1].item() == 2 * 3 + 1


def _model():
    from mmdet3d.registry import MODELS
    cfg = dict(
        type='ShelfOccNet',
        data_preprocessor=dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                               std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32),
        img_backbone=dict(type='mmdet.ResNet', depth=18, base_channels=8, out_indices=(2, 3)),
        img_neck=dict(type='mmdet.FPN', in_channels=[32, 64], out_channels=16, num_outs=2),
        view_transform=dict(type='ShelfOccLSSViewTransform', in_channels=16, out_channels=8,
                            depth_bins=(1.0, 41.0, 2.0), bev_size=(25, 25)),
        bev_encoder=dict(type='ShelfOccBEVEncoder', in_channels=8, out_channels=16,
                         mid_channels=(16, 16), num_blocks=(1, 1)),
        occ_head=dict(type='ShelfOccChannelToHeightHead', in_channels=16, mid_channels=8,
                      upsample_logits=True),
        losses=dict(ce=dict(type='ShelfOccCrossEntropyLoss'),
                    geo=dict(type='ShelfOccSceneClassAffinityLoss', mode='geo', loss_weight=0.5)))
    return MODELS.build(cfg)


def test_loss_falls_and_predicts(tiny_root, plugin):
    from mmdet3d.registry import DATASETS
    from mmengine.dataset import pseudo_collate
    torch.manual_seed(0)
    ds = DATASETS.build(dict(
        type='ShelfOccDataset', data_root=str(tiny_root), ann_file='infos/tiny_infos.pkl', train_on_gt=True,
        pipeline=[dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
                  dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
                  dict(type='LoadShelfOccLabels'), dict(type='PackShelfOccInputs')]))
    model = _model()
    batch = model.data_preprocessor(pseudo_collate([ds[0], ds[1]]), training=True)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    first = None
    for _ in range(8):
        losses = model(**batch, mode='loss')
        assert set(losses) == {'loss_ce', 'loss_geo'}
        total = sum(losses.values())
        first = total.item() if first is None else first
        opt.zero_grad()
        total.backward()
        opt.step()
    assert total.item() < 0.75 * first
    model.eval()
    with torch.no_grad():
        out = model(**model.data_preprocessor(pseudo_collate([ds[2]])), mode='predict')
    sem = out[0].pred_occ.semantics
    assert sem.shape == (200, 200, 16) and sem.dtype == torch.uint8 and int(sem.max()) <= 17


def test_bad_label_ids_in_loss(plugin):
    from mmdet3d.structures import Det3DDataSample
    from mmengine.structures import BaseDataElement
    model = _model()
    ds = Det3DDataSample(metainfo=dict(token='bad'))
    sem = torch.full((200, 200, 16), 17, dtype=torch.long)
    sem[0, 0, 0] = 30
    ds.gt_occ = BaseDataElement(voxel_semantics=sem, mask_train=torch.ones(200, 200, 16, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"outside 0..17.*'bad'"):
        model.loss(torch.zeros(1, 200, 200, 16, 18), [ds])
