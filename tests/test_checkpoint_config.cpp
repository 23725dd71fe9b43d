// Constructor strings and Hugging Face configs: parsed as data, never evaluated.
#include <gtest/gtest.h>

#include <cmath>

#include "model/architecture/model_config.h"
#include "model/architecture/model_description.h"

using namespace r3;

TEST(ModelConfig, ParsesTheOfficialDust3rString) {
  const std::string s =
      "AsymmetricCroCo3DStereo(pos_embed='RoPE100', patch_embed_cls='ManyAR_PatchEmbed', img_size=(512, 512), "
      "head_type='dpt', output_mode='pts3d', depth_mode=('exp', -inf, inf), conf_mode=('exp', 1, inf), "
      "enc_embed_dim=1024, enc_depth=24, enc_num_heads=16, dec_embed_dim=768, dec_depth=12, dec_num_heads=12)";
  const ModelConfig c = parse_constructor(s);
  EXPECT_EQ(c.class_name, "AsymmetricCroCo3DStereo");
  EXPECT_EQ(c.get_int("enc_depth", 0), 24);
  EXPECT_EQ(c.get_string("pos_embed", ""), "RoPE100");
  const ConfigValue* d = c.find("depth_mode");
  ASSERT_NE(d, nullptr);
  ASSERT_EQ(d->type, ConfigValue::Type::Tuple);
  EXPECT_EQ(d->items[0].s, "exp");
  EXPECT_TRUE(std::isinf(d->items[1].f) && d->items[1].f < 0);
  EXPECT_TRUE(std::isinf(d->items[2].f) && d->items[2].f > 0);
  EXPECT_EQ(c.find("conf_mode")->items[1].type, ConfigValue::Type::Int);
  EXPECT_EQ(c.to_python(), s);  // the repr reproduces the official text

  const ModelDescription m = describe_config(c);
  EXPECT_EQ(m.kind, ModelDescription::Kind::DUSt3R);
  EXPECT_EQ(m.enc_mlp_dim, 4096);
  EXPECT_EQ(m.dec_mlp_dim, 3072);
  EXPECT_EQ(m.enc_head_dim(), 64);
  EXPECT_EQ(m.dpt_hooks(), (std::array<int, 4>{0, 6, 9, 12}));
  EXPECT_EQ(m.head_type, ModelDescription::HeadType::Dpt);
  EXPECT_EQ(m.img_size, (std::array<int, 2>{512, 512}));
}

TEST(ModelConfig, LiteralsOfEveryKind) {
  const ModelConfig c = parse_constructor(
      "m.Regist3R( a=1, b=-2.5e-3, c=\"dq\", d='sq\\'x', e=True, f=False, g=None, h=(1,), i=[1, [2, (3, 4)]], "
      "j=float('-inf'), k=-inf, l=1_000, m=(7), )");
  EXPECT_EQ(c.class_name, "Regist3R");
  EXPECT_EQ(c.find("b")->f, -2.5e-3);
  EXPECT_EQ(c.find("c")->s, "dq");
  EXPECT_EQ(c.find("d")->s, "sq'x");
  EXPECT_TRUE(c.get_bool("e", false));
  EXPECT_FALSE(c.get_bool("f", true));
  EXPECT_EQ(c.find("g")->type, ConfigValue::Type::None);
  EXPECT_EQ(c.find("h")->repr(), "(1,)");
  EXPECT_EQ(c.find("i")->repr(), "[1, [2, (3, 4)]]");
  EXPECT_EQ(c.find("j")->repr(), "-inf");
  EXPECT_EQ(c.find("k")->repr(), "-inf");
  EXPECT_EQ(c.get_int("l", 0), 1000);
  EXPECT_EQ(c.find("m")->type, ConfigValue::Type::Int);  // (7) is 7, not a tuple
  EXPECT_EQ(config_float(0.0001).repr(), "0.0001");
  EXPECT_EQ(config_float(2).repr(), "2.0");
}

TEST(ModelConfig, RefusesCodeAndMalformedText) {
  for (const char* bad : {"X(a=__import__('os').system('true'))", "X(a=eval('1'))", "X(1, 2)", "X(a=1", "X(a=1) + 1",
                          "X(a='unterminated)", "(a=1)", "X(a=1,, b=2)", "X(a=lambda: 0)", "X(a={'k': 1})",
                          "X(a=99999999999999999999999)"}) {
    SCOPED_TRACE(bad);
    EXPECT_THROW(parse_constructor(bad), Error);
  }
  std::string deep = "X(a=" + std::string(100, '[') + std::string(100, ']') + ")";
  EXPECT_THROW(parse_constructor(deep), Error);
  try {
    parse_constructor("X(a=os.system)");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("only literals"), std::string::npos) << e.what();
  }
}

TEST(ModelConfig, HuggingFaceJsonWithInfinity) {
  const std::string j = R"({"enc_depth": 24, "depth_mode": ["exp", -Infinity, Infinity], "conf_mode": ["exp", 1, Infinity],
                            "name": "not -Infinity here", "nan": NaN, "landscape_only": false, "img_size": [512, 512]})";
  const ModelConfig c = parse_hf_config(j, "config.json");
  EXPECT_EQ(c.kwargs.front().first, "enc_depth");  // file order kept
  EXPECT_EQ(c.get_int("enc_depth", 0), 24);
  EXPECT_EQ(c.find("depth_mode")->repr(), "['exp', -inf, inf]");
  EXPECT_EQ(c.get_string("name", ""), "not -Infinity here");
  EXPECT_TRUE(std::isnan(c.find("nan")->f));
  EXPECT_FALSE(c.get_bool("landscape_only", true));
  EXPECT_THROW(parse_hf_config("{\"a\": Infinityy}", "c.json"), Error);
  EXPECT_THROW(parse_hf_config("[1, 2]", "c.json"), Error);
}

TEST(ModelConfig, DescriptionRefusals) {
  auto refuse = [](const std::string& ctor, const std::string& what) {
    try {
      describe_config(parse_constructor(ctor));
      ADD_FAILURE() << ctor << " should be refused";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refuse("AsymmetricMASt3R(pos_embed='RoPE100')", "not supported yet");
  refuse("CroCoNet(pos_embed='RoPE100')", "unsupported model class");
  refuse("AsymmetricCroCo3DStereo()", "pos_embed='cosine'");  // the CroCo default
  refuse("AsymmetricCroCo3DStereo(pos_embed='RoPE100', head_type='dpt', dec_depth=8)", "dec_depth > 9");
  refuse("AsymmetricCroCo3DStereo(pos_embed='RoPE100', enc_embed_dim=100, enc_num_heads=3)", "head dim");
  refuse("AsymmetricCroCo3DStereo(pos_embed='RoPE100', head_type='catmlp+dpt')", "head_type");
  refuse("AsymmetricCroCo3DStereo(pos_embed='RoPE100', enc_depth=-1)", "enc_depth");
  refuse("AsymmetricCroCo3DStereo(pos_embed='RoPE100', depth_mode='exp')", "depth_mode");
  const ModelDescription d = describe_config(parse_constructor("Regist3R(pos_embed='RoPE64', conf_mode=None)"));
  EXPECT_EQ(d.rope_base, 64.0f);
  EXPECT_FALSE(d.has_conf);
  EXPECT_EQ(d.head_out_channels, 3);
  EXPECT_EQ(ModelDescription::from_json(d.to_json()), d);
}

#include "model/checkpoint/checkpoint.h"

TEST(ModelConfig, DptAliasNames) {
  EXPECT_EQ(dpt_alias_of("downstream_head1.dpt.scratch.layer1_rn.weight"), "downstream_head1.dpt.scratch.layer_rn.0.weight");
  EXPECT_EQ(dpt_alias_of("downstream_head.dpt.scratch.layer_rn.3.weight"), "downstream_head.dpt.scratch.layer4_rn.weight");
  EXPECT_EQ(dpt_alias_of("downstream_head.dpt.scratch.layer5_rn.weight"), "");
  EXPECT_EQ(dpt_alias_of("downstream_head.dpt.scratch.layer_rn.4.weight"), "");
  EXPECT_EQ(dpt_alias_of("downstream_head.dpt.scratch.layer1_rnx.weight"), "");
  EXPECT_EQ(dpt_alias_of("downstream_head.dpt.scratch.refinenet1.out_conv.weight"), "");
  EXPECT_EQ(dpt_alias_of("enc_blocks.0.attn.qkv.weight"), "");
}
