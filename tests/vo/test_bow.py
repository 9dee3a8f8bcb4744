import cv2
import numpy as np
import pytest

from omnivo.errors import InputError
from omnivo.vo.bow import (DESCRIPTOR_BYTES, VOCABULARY_FILE, BowDatabase, BowDescriber, BowDescriptor, Vocabulary,
                           heading_aligned_similarity, histogram, similarity, train_vocabulary)
from omnivo.vo.place_recognition import describe

H, W = 128, 256


def place(seed: int) -> np.ndarray:
    """(H, W) uint8 grey ERP image of a random blobby 'place' (corners for ORB everywhere)."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(0, 255, (H // 8, W // 8)).astype(np.float32)
    img = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_NEAREST)
    img = cv2.GaussianBlur(img, (0, 0), 1.5) + rng.normal(0, 4, (H, W)).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def describer():
    return BowDescriber()


def random_descriptors(seed: int, images: int = 6, per_image: int = 80) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (per_image, DESCRIPTOR_BYTES), dtype=np.uint8) for _ in range(images)]


class TestTrainVocabulary:
    def test_deterministic_for_a_seed(self):
        images = random_descriptors(1)
        a, b = train_vocabulary(images, 20, iterations=3, seed=5), train_vocabulary(images, 20, iterations=3, seed=5)
        np.testing.assert_array_equal(a.words, b.words)
        np.testing.assert_array_equal(a.idf, b.idf)
        assert not np.array_equal(a.words, train_vocabulary(images, 20, iterations=3, seed=6).words)

    def test_words_are_the_majority_of_well_separated_clusters(self):
        rng = np.random.default_rng(2)
        centres = rng.integers(0, 256, (3, DESCRIPTOR_BYTES), dtype=np.uint8)
        bits = np.unpackbits(centres, axis=1)
        noisy = []
        for c in bits:      # 40 copies of each centre with 10 of 256 bits flipped
            for _ in range(40):
                flip = np.zeros(256, np.uint8)
                flip[rng.choice(256, 10, replace=False)] = 1
                noisy.append(np.packbits(c ^ flip))
        vocab = train_vocabulary([np.array(noisy)], 3, iterations=5, seed=0)
        assert sorted(map(bytes, vocab.words)) == sorted(map(bytes, centres))

    def test_idf_is_low_for_words_in_every_image(self):
        common = np.full((5, DESCRIPTOR_BYTES), 0, np.uint8)
        rare = np.full((5, DESCRIPTOR_BYTES), 255, np.uint8)
        images = [common, common, np.concatenate([common, rare])]
        vocab = train_vocabulary(images, 2, iterations=2, seed=0)
        w_common = vocab.quantise(common[:1])[0]
        assert vocab.idf[w_common] == pytest.approx(0.0)
        assert vocab.idf[1 - w_common] == pytest.approx(np.log(3.0))

    def test_too_few_descriptors_is_an_input_error(self):
        with pytest.raises(InputError, match="descriptors for 100 words"):
            train_vocabulary(random_descriptors(0, images=1, per_image=10), 100)


class TestVocabularyFile:
    def test_the_committed_vocabulary_loads(self):
        vocab = Vocabulary.load()
        assert vocab.words.shape[1] == DESCRIPTOR_BYTES and 500 <= len(vocab) <= 5000
        assert np.all(vocab.idf >= 0) and np.all(np.isfinite(vocab.idf))
        assert VOCABULARY_FILE.stat().st_size < 1_000_000

    def test_save_load_round_trip(self, tmp_path):
        vocab = train_vocabulary(random_descriptors(3), 10, iterations=2)
        vocab.save(tmp_path / "v.npz")
        back = Vocabulary.load(tmp_path / "v.npz")
        np.testing.assert_array_equal(back.words, vocab.words)
        np.testing.assert_array_equal(back.idf, vocab.idf)

    def test_a_wrong_file_is_an_input_error_naming_it(self, tmp_path):
        (tmp_path / "bad.npz").write_text("no")
        with pytest.raises(InputError, match="bad.npz"):
            Vocabulary.load(tmp_path / "bad.npz")


class TestHistogram:
    def test_tf_idf_l1_normalised(self):
        vocab = Vocabulary(np.zeros((3, DESCRIPTOR_BYTES), np.uint8), np.array([1.0, 2.0, 0.5], np.float32))
        h = histogram(np.array([0, 0, 1, 2]), vocab)
        # tf (0.5, 0.25, 0.25) · idf (1, 2, 0.5) = (0.5, 0.5, 0.125) / 1.125
        np.testing.assert_allclose(h.dense(3), np.array([0.5, 0.5, 0.125]) / 1.125, rtol=1e-6)

    def test_similarity_is_one_minus_half_the_l1_distance(self):
        a = BowDescriptor(np.array([0, 2], np.uint16), np.array([0.75, 0.25], np.float32))
        b = BowDescriptor(np.array([1, 2], np.uint16), np.array([0.5, 0.5], np.float32))
        assert similarity(a, b) == pytest.approx(1 - 0.5 * np.abs(a.dense(3) - b.dense(3)).sum())
        assert similarity(a, a) == pytest.approx(1.0)


class TestDescriber:
    def test_a_quarter_turn_permutes_the_faces_and_keeps_the_histogram(self, describer):
        img = place(0)
        a = describer(img)
        for quarter in (1, 2, 3):
            assert similarity(a, describer(np.roll(img, quarter * W // 4, axis=1))) > 0.9

    def test_a_quarter_turn_permutes_the_side_faces_exactly(self, describer):
        img = place(0)
        faces, turned = describer.faces(img), describer.faces(np.roll(img, W // 4, axis=1))
        # rolling the ERP by +W/4 columns (content moves to larger longitudes) brings the left face's view
        # to the front
        assert np.abs(turned[0].astype(int) - faces[3].astype(int)).max() <= 1

    def test_another_place_scores_lower_than_the_same_place(self, describer):
        img = place(0)
        a = describer(img)
        noise = np.random.default_rng(9).normal(0, 3, img.shape)
        again = np.clip(np.roll(img, W // 4, axis=1) + noise, 0, 255).astype(np.uint8)  # turned, new sensor noise
        others = [similarity(a, describer(place(seed))) for seed in (1, 2, 3)]
        assert similarity(a, describer(again)) > max(others) + 0.2
        # an arbitrary yaw changes the faces' perspective: less similar, still above another place
        assert similarity(a, describer(np.roll(img, 37, axis=1))) > max(others)


class TestHeadingAlignedSimilarity:
    @pytest.mark.parametrize("columns", [37, -101, 5])
    def test_the_fourier_yaw_undoes_an_arbitrary_turn(self, describer, columns):
        img = place(0)
        turned = np.roll(img, columns, axis=1)
        plain = similarity(describer(img), describer(turned))
        aligned = heading_aligned_similarity(describer, turned, describe(turned), describe(img), describer(img))
        assert aligned > 0.95 and aligned > plain + 0.2


class TestBowDatabase:
    def test_query_skips_recent_and_ranks_by_similarity(self, describer):
        db = BowDatabase()
        descs = {i: describer(place(i)) for i in range(4)}
        for i, d in descs.items():
            db.add(i * 100, d)
        hits = db.query(descs[1], before=350, skip_recent=100, top=2)
        assert hits[0][0] == 100 and hits[0][1] == pytest.approx(1.0, abs=1e-5)
        assert [i for i, _ in hits] != [] and all(i < 250 for i, _ in hits)
        assert hits[1][1] == pytest.approx(similarity(descs[1], descs[hits[1][0] // 100]), abs=1e-5)

    def test_capacity_bounds_the_database(self, describer):
        db = BowDatabase(capacity=2)
        for i in range(3):
            db.add(i, describer(place(i)))
        assert db.indices == [1, 2] and db.nbytes() == sum(d.nbytes for d in db.descriptors)
